"""The 10,000-posture fit's kernels give the numbers of the code they replace, bit for bit.

The reference implementations below are the previous ones (main b8d0cc5),
copied verbatim: the twists of every column with one ``einsum`` per slot,
and the point kernel with the boolean mask and six gathers per block.
"""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pytest

import calib.kinematics.jacobian as jac
from calib.kinematics.chain import chain_frames
from calib.kinematics.model import RobotModel, Site
from calib.kinematics.transforms import rot_y, rot_z
from tests.models import a4, rprprr_random, six_r_perturbed


def _reference_twists(model: RobotModel, frames) -> tuple[np.ndarray, np.ndarray]:
    n = model.n_joints
    N = frames.theta.shape[0]
    ex, ey, ez = np.eye(3)
    twist = np.zeros((6, N, len(model.parameters)))
    for i in range(n + 1):
        A = frames.T_world_slot[i]
        R_A = A[:, :3, :3]
        alpha, beta = model.shape[i, 3], model.shape[i, 4]
        origin = (A[:, :3, 3] + R_A @ model.shape[i, :3]).T  # (3, N)
        Rz = rot_z(alpha)
        local = np.stack([ez, Rz @ ey, Rz @ rot_y(beta) @ ex])
        u = np.einsum("nij,kj->ink", R_A, local)
        twist[3:, :, 6 * i : 6 * i + 3] = R_A.transpose(1, 0, 2)
        twist[:3, :, 6 * i + 3 : 6 * i + 6] = u
        twist[3:, :, 6 * i + 3 : 6 * i + 6] = jac._cross(origin[:, :, None], u)
    axis = frames.T_world_joint[:, :, :3, 2].transpose(2, 1, 0)  # (3, N, n)
    origin = frames.T_world_joint[:, :, :3, 3].transpose(2, 1, 0)
    rev = np.array([j == "R" for j in model.joints])
    joint = np.concatenate([axis * rev, np.where(rev, jac._cross(origin, axis), axis)])
    V = frames.readings
    i0 = 6 * (n + 1)
    twist[:, :, i0 : i0 + n] = joint
    twist[:, :, i0 + n : i0 + 2 * n] = joint * V
    for p in model.parameters:
        if p.kind == "poly":
            twist[:, :, p.index] = joint[:, :, p.slot - 1] * V[:, p.slot - 1] ** p.component
    return twist, jac._first_slots(model)


def _reference_point_jacobian(model, frames, twists, params, posture, sites):
    est = np.asarray(params, dtype=int)
    q = np.asarray(posture, dtype=int)
    order = {s.name: i for i, s in enumerate(model.sites)}
    site_index = np.fromiter(map(order.__getitem__, sites), dtype=int, count=len(q))
    link = np.array([s.link for s in model.sites], dtype=int)[site_index]
    xyz = np.array([s.xyz for s in model.sites]).reshape(-1, 3)[site_index]
    T = frames.T_world_slot[link, q]
    p_world = np.einsum("nij,nj->ni", T[:, :3, :3], xyz) + T[:, :3, 3]
    twist, first = twists
    first_est = first[est]
    dp = np.empty((len(q), 3, len(est)))
    for a in range(0, len(q), 1024):
        b = min(a + 1024, len(q))
        qb = q[a:b]
        wx, wy, wz, vx, vy, vz = (twist[c][qb][:, est] for c in range(6))
        mask = first_est[None, :] <= link[a:b, None]
        px, py, pz = (p_world[a:b, c, None] for c in range(3))
        dp[a:b, 0] = (wy * pz - wz * py + vx) * mask
        dp[a:b, 1] = (wz * px - wx * pz + vy) * mask
        dp[a:b, 2] = (wx * py - wy * px + vz) * mask
    point_site = None
    for col, idx in enumerate(est):
        p = model.parameters[idx]
        if p.kind != "site":
            continue
        if point_site is None:
            point_site = np.asarray(sites, dtype=object)
        sel = point_site == p.name.rsplit(".", 1)[0]
        dp[sel, :, col] = T[sel, :3, p.component]
    return p_world, dp


#: three balls on the tool, as on the shipped example (inches)
BALLS = tuple(
    Site(f"ball{i + 1}", 5, np.array(xyz) * 0.0254)
    for i, xyz in enumerate([(1.0, 0.0, -2.0), (-0.5, 0.8, -2.0), (-0.5, -0.8, -2.0)])
)


def _a4(rng):
    return a4(sites=BALLS)


def _a4_with_zeros(rng):
    """The A4 (a prismatic joint) with signed zeros among the values (signs of zeros count)."""
    model = a4(sites=BALLS)
    shape = model.shape.copy()
    shape[1, 3:5] = -0.0, 0.0
    return replace(model, shape=shape)


MODELS = {
    "a4": _a4,
    "a4 zeros": _a4_with_zeros,
    "6R poly": six_r_perturbed,
    "RPRPRR poly sites": rprprr_random,
}


def _case(name: str, N: int = 2500):
    rng = np.random.default_rng(7)
    model = MODELS[name](rng)
    V = rng.uniform(-3000.0, 3000.0, (N, model.n_joints))
    V[::11, 0] = 0.0  # theta = theta0 exactly at some postures
    return model, chain_frames(model, V), rng


def _bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("name", sorted(MODELS))
def test_twists_equal_the_einsum_twists(name):
    model, frames, rng = _case(name)
    ref, first = _reference_twists(model, frames)
    got, got_first = jac.parameter_twists(model, frames)
    assert _bits(got, ref) and _bits(got_first, first)
    m = len(model.parameters)
    # a subset in another order, with a repeated column: each column as in the full array
    cols = np.concatenate([rng.permutation(m)[: m // 2], [m // 3, m // 3]])
    sub, sub_first = jac.parameter_twists(model, frames, cols)
    assert _bits(sub, ref[:, :, cols]) and _bits(sub_first, first[cols])


@pytest.mark.parametrize("name", sorted(MODELS))
def test_point_kernel_equals_the_masked_kernel(name):
    """The kernel on the selected columns' twists gives the previous kernel's numbers."""
    model, frames, rng = _case(name, 700)
    if name == "a4":  # points on several links: the masks differ within a block
        extra = (Site("elbow", 2, np.array([0.1, 0.02, -0.03])), Site("wrist", 4, np.zeros(3)))
        model = replace(model, sites=(*model.sites, *extra))
    names = [s.name for s in model.sites]
    P = 3 * 700
    posture = np.sort(rng.integers(0, 700, P))
    sites = [names[i] for i in rng.integers(0, len(names), P)]
    m = len(model.parameters)
    est = np.sort(rng.permutation(m)[: (2 * m) // 3])
    twists = _reference_twists(model, frames)
    ref = _reference_point_jacobian(model, frames, twists, est, posture, sites)
    whole = jac.point_jacobian(model, frames, twists, est, posture, sites)
    sel = jac.parameter_twists(model, frames, est)
    got = jac.point_jacobian(model, frames, sel, est, posture, sites, selected=True)
    for out in (whole, got):
        assert _bits(out[0], ref[0]) and _bits(out[1], ref[1])


def test_point_kernel_sites_on_the_last_link_skip_the_mask():
    """Every point on the last link (the usual fit): the unmasked path, the same numbers."""
    model, frames, _rng = _case("a4", 1500)
    posture = np.repeat(np.arange(1500), 3)
    sites = [s.name for s in model.sites] * 1500
    est = np.arange(len(model.parameters))
    twists = _reference_twists(model, frames)
    assert twists[1].max() <= min(s.link for s in model.sites)
    ref = _reference_point_jacobian(model, frames, twists, est, posture, sites)
    mine = jac.parameter_twists(model, frames)
    got = jac.point_jacobian(model, frames, mine, est, posture, sites)
    assert _bits(got[1], ref[1])


@pytest.mark.parametrize("N", [1, 3, 1000, 20000])
def test_rotated_axes_equal_einsum_with_signed_zeros(N):
    """The written-out sum is einsum's, signed zeros included (a -0.0 sum stays +0.0)."""
    rng = np.random.default_rng(N)
    A = rng.standard_normal((N, 4, 4))
    A.flat[::7] = -0.0
    A.flat[::11] = 0.0
    R_A = A[:, :3, :3]
    local = rng.standard_normal((3, 3))
    local[0] = 0.0, -0.0, 1.0
    local[1, 0], local[2, 1] = -0.0, 0.0
    ref = np.einsum("nij,kj->ink", R_A, local)
    R = np.ascontiguousarray(R_A.transpose(1, 2, 0))  # component-major, as the twists pass it
    for k in range(3):
        assert _bits(jac._rotated(R, local, k), np.ascontiguousarray(ref[:, :, k]))


def test_median_is_numpys_bit_for_bit():
    """The robust scales' median without numpy.ma: numpy's number, NaN rule included."""
    from calib.static.median import median

    rng = np.random.default_rng(11)
    cases = [rng.standard_normal(n) for n in (1, 2, 3, 4, 5, 100, 101, 90000, 90001)]
    cases += [np.abs(rng.standard_normal(1000)).round(2), np.zeros(6), np.array([-0.0, 0.0])]
    cases += [np.array([1.0, np.nan, 2.0]), np.array([np.inf, 1.0, -np.inf, 2.0])]
    cases += [np.array([3.0, 1.0, 2.0, 1e308, 1e308])]
    for x in cases:
        ours, theirs = median(x), np.median(x)
        assert type(ours) is type(theirs)
        assert np.asarray(ours).tobytes() == np.asarray(theirs).tobytes(), x[:5]
    assert median(np.array([1.0, 1e308, 1e308, 2.0])) == np.median([1.0, 1e308, 1e308, 2.0])


H = "posture,site,V1,V2,V3,V4,x,y,z\n"
HA = "posture,site,V1,V2,V3,V4,x,y,z,phi1,phi2,phi3,weight\n"
READS = {
    "attitude and weight": HA
    + "1,ball1,10,20,30,40,1.5,-2,3e1,1,2,3,0.5\n2,ball1,1,2,3,4,1,2,3,4,5,6,2\n",
    "attitude empty": HA + "1,ball1,10,20,30,40,1.5,-2,3e1,,,,1\n",
    "negative weight": HA + "1,ball1,10,20,30,40,1,2,3,1,2,3,-1\n",
    "site first": "site,posture,V1,V2,V3,V4,x,y,z\nball1,1,10,20,30,40,1,2,3\n",
    "repeated point": H + "1,ball1,1,2,3,4,1,2,3\n1,ball1,1,2,3,4,1,2,3\n",
    "two readings": H + "1,ball1,1,2,3,4,1,2,3\n1,ball2,1,2,3,5,1,2,3\n",
    "unknown site": "posture,site,V1,V2,V3,V4,x,y,z\n1,ball9,1,2,3,4,1,2,3\n",
    "empty posture": "posture,site,V1,V2,V3,V4,x,y,z\n,ball1,1,2,3,4,1,2,3\n",
    "word": "posture,site,V1,V2,V3,V4,x,y,z\n1,ball1,1,2,3,4,1,2,x\n",
    "overflow": "posture,site,V1,V2,V3,V4,x,y,z\n1,ball1,1,2,3,4,1,2,1e999\n",
    "bad number": "posture,site,V1,V2,V3,V4,x,y,z\n1,ball1,1,2,3,4,1,2,1-2\n",
    "cell missing": "posture,site,V1,V2,V3,V4,x,y,z\n1,ball1,1,2,3,4,1,2\n",
    # 21 characters: Decimal times the inch, not float times the inch (another number)
    "long number": H + "1,ball1,1,2,3,4,1,2,5.7418746259291992828\n",
    "implausible": "posture,site,V1,V2,V3,V4,x,y,z\n1,ball1,1,2,3,4,1,2,1e9\n",
}


def _record(path, model):
    from calib.errors import CalibInputError
    from calib.io import read_measurements

    try:
        d = read_measurements(path, model)
    except CalibInputError as e:
        return str(e)
    arrays = [(a.tobytes(), a.strides, a.dtype.str) for a in (d.readings, d.position, d.attitude)]
    arrays += [(a.tobytes(), a.strides, a.dtype.str) for a in (d.weight, d.lines)]
    return (d.posture, d.site, d.source, *arrays)


@pytest.mark.parametrize("case", [*sorted(READS), "example", "holdout", "10k-like"])
def test_numbers_read_by_numpy_as_by_the_column_and_line_paths(monkeypatch, tmp_path, case):
    """numpy's reader, the column-by-column split and the line-by-line loop give one set."""
    import calib.io.measurements_csv as mcsv
    from bench.examples import A4_EXAMPLE_DIR
    from calib.io import read_measurements as read
    from calib.io import read_model, write_measurements

    model = read_model(A4_EXAMPLE_DIR / "model.toml")
    path = tmp_path / "d.csv"
    if case in READS:
        path.write_text(READS[case])
    elif case == "10k-like":  # random readings and positions at 8 significant digits
        data = read(A4_EXAMPLE_DIR / "data.csv", model)
        rng = np.random.default_rng(5)
        pos = data.position + rng.standard_normal(data.position.shape) * 1e-3
        write_measurements(replace(data, position=pos), model, path, float_format="%.8g")
    else:
        path.write_bytes(
            (A4_EXAMPLE_DIR / f"{'data' if case == 'example' else case}.csv").read_bytes()
        )
    calls = []
    numeric = mcsv._numeric_set
    monkeypatch.setattr(mcsv, "_numeric_set", lambda *a: calls.append(1) or numeric(*a))
    fast = _record(path, model)
    if case in ("example", "holdout", "10k-like", "attitude and weight"):
        assert calls and not isinstance(fast, str)  # numpy's reader read it
    monkeypatch.setattr(mcsv, "_numeric_set", lambda *a: None)
    assert _record(path, model) == fast
    monkeypatch.setattr(mcsv, "_simple_lines", lambda text: None)
    assert _record(path, model) == fast


@pytest.mark.parametrize("n", [5, 30, 8192, 9000, 20000])
def test_scaled_factor_equals_the_factor_of_the_scaled_matrix(n):
    """Scaling block by block as the blocks are factored: the same triangle, bit for bit."""
    from calib.static.linalg import scaled_triangular_factor, triangular_factor

    rng = np.random.default_rng(n)
    X = rng.standard_normal((n, 12)) * np.logspace(-3, 3, 12)
    X[:, 4] = 0.0
    X[::2, 4] = -0.0  # a column of signed zeros: set to +0.0 after the scaling
    X[::3, 7] = -0.0
    zero = np.zeros(12, bool)
    zero[4] = True
    D = np.where(zero, 1.0, np.linalg.norm(X, axis=0))
    Xs = X / D
    Xs[:, zero] = 0.0
    assert _bits(scaled_triangular_factor(X, D, zero), triangular_factor(Xs))
    F = np.asfortranarray(X)  # another layout, the same numbers
    assert _bits(scaled_triangular_factor(F, D, zero), triangular_factor(Xs))


# -- session 20: the reader's labels and spaces, the posture check, the kept points --------
#: the previous code (main 0b7e9b0), verbatim: the space test, the label patterns, the
#: posture check with np.unique, MeasurementSet.postures and the kept points
_OLD_ASCII_SPACE = re.compile(r"[ \t\r\x0b\x0c\x1c-\x1f]")
_OLD_POSTURES = re.compile(r"^([^,\n]*),", re.MULTILINE)
_OLD_SITES = re.compile(r"^[^,\n]*,([^,\n]*),", re.MULTILINE)


def _old_postures(d):
    labels = list(dict.fromkeys(d.posture))
    where = {p: k for k, p in enumerate(labels)}
    index = np.fromiter(map(where.__getitem__, d.posture), dtype=int, count=len(d))
    start = dict(zip(reversed(d.posture), range(len(d) - 1, -1, -1), strict=True))
    first = list(map(start.__getitem__, labels))
    return labels, index, d.readings[first]


def _old_check_passes(posture, site, V) -> bool:
    """The fast path of the old check: True when it returned without the loop."""
    labels, names = list(map(str, posture)), list(map(str, site))
    n = len(labels)
    p_of = {p: k for k, p in enumerate(dict.fromkeys(labels))}
    s_of = {s: k for k, s in enumerate(dict.fromkeys(names))}
    pc = np.fromiter(map(p_of.__getitem__, labels), dtype=np.int64, count=n)
    sc = np.fromiter(map(s_of.__getitem__, names), dtype=np.int64, count=n)
    if np.unique(pc * max(len(s_of), 1) + sc).size == n:
        first_point = np.unique(pc, return_index=True)[1]  # of each posture
        if np.array_equal(V, V[first_point[pc]]):
            return True
    return False


def test_space_search_is_the_pattern():
    """Every ASCII character: the per-character search refuses what the pattern refused."""
    import calib.io.measurements_csv as mcsv

    for code in range(128):
        c = chr(code)
        for text in (f"a{c}b\n", f"{c}", f"x,y\n1,{c}2\n", f"p{c}"):
            old = None if _OLD_ASCII_SPACE.search(text) else "kept"
            new = None if any(map(text.__contains__, mcsv._ASCII_SPACE)) else "kept"
            assert old == new, repr(text)


@pytest.mark.parametrize("ending", ["\n", ""])
def test_labels_sliced_at_the_commas_are_the_patterns(monkeypatch, tmp_path, ending):
    """Posture and site labels sliced at each line's first commas: the old patterns' labels."""
    import calib.io.measurements_csv as mcsv
    from bench.examples import A4_EXAMPLE_DIR
    from calib.io import read_measurements, read_model

    model = read_model(A4_EXAMPLE_DIR / "model.toml")
    rng = np.random.default_rng(3)
    alphabet = np.array(list("ab.-+eE019_XYZ/:;!?'()[]{}<>=*&%$@^~|"))
    rows = []
    for i in range(400):  # a number in each label: no posture twice
        label = "".join(rng.choice(alphabet, rng.integers(0, 8))) + str(i)
        for k in rng.permutation(3)[: rng.integers(1, 4)]:
            xyz = ",".join(map(str, rng.integers(-9, 9, 3)))
            rows.append(f"{label},ball{k + 1},1,2,3,4,{xyz}")
    body = "\n".join(rows) + ending
    path = tmp_path / "d.csv"
    path.write_text("posture,site,V1,V2,V3,V4,x,y,z\n" + body)
    calls = []
    numeric = mcsv._numeric_set
    monkeypatch.setattr(mcsv, "_numeric_set", lambda *a: calls.append(numeric(*a)) or calls[-1])
    d = read_measurements(path, model)
    assert calls and calls[-1] is not None  # numpy's path read the file (no fallback)
    assert d.posture == tuple(_OLD_POSTURES.findall(body))
    assert d.site == tuple(_OLD_SITES.findall(body))


def _sets(rng):
    """Measurement sets: postures in scrambled order, repeated labels, one point, none."""
    from calib.static.measurements import MeasurementSet

    out = []
    for n_post, k in ((50, 3), (7, 1), (1, 1), (200, 4)):
        labels = rng.permutation([f"p{i}" for i in range(n_post)])
        V = rng.uniform(-1e4, 1e4, (n_post, 4)).round()
        posture = [lab for lab in labels for _ in range(k)]
        site = [f"ball{j + 1}" for _ in labels for j in range(k)]
        order = rng.permutation(len(posture))  # the points of a posture apart
        Vp = np.repeat(V, k, axis=0)[order]
        out.append(
            MeasurementSet(
                tuple(np.array(posture)[order]),
                tuple(np.array(site)[order]),
                Vp,
                rng.standard_normal((len(order), 3)),
            )
        )
    out.append(MeasurementSet((), (), np.zeros((0, 4)), np.zeros((0, 3))))
    return out


def test_postures_found_by_the_check_are_the_old_ones():
    """postures() from the set's check: labels, codes and readings of the old code, bit for bit."""
    rng = np.random.default_rng(9)
    for d in _sets(rng):
        for sub in (d, d.subset(np.arange(len(d)) % 3 != 1)):
            new, old = sub.postures(), _old_postures(sub)
            assert new[0] == old[0]
            assert _bits(new[1], old[1]) and _bits(new[2], old[2])
            new[0].append("x")  # callers own what they get
            new[1][:] = -1
            assert sub.postures()[0] == old[0] and _bits(sub.postures()[1], old[1])


def test_posture_check_verdicts_are_the_old_ones():
    """Repeated points and differing readings: refused as before; clean sets pass as before."""
    from calib.static.measurements import _check_postures

    rng = np.random.default_rng(4)
    for d in _sets(rng):
        P, S, V = list(d.posture), list(d.site), d.readings.copy()
        assert (_check_postures(P, S, V) is not None) == _old_check_passes(P, S, V)
        if len(d) < 2:
            continue
        dup = ([*P, P[-1]], [*S, S[-1]], np.vstack([V, V[-1]]))  # a point twice
        assert not _old_check_passes(*dup)
        with pytest.raises(ValueError, match="appears twice"):
            _check_postures(*dup)
        W = V.copy()
        W[-1, 2] += 1.0  # a posture with two readings (if it has two points)
        if _old_check_passes(P, S, W):  # its only point
            assert _check_postures(P, S, W) is not None
        else:
            with pytest.raises(ValueError, match="readings that differ"):
                _check_postures(P, S, W)


def test_kept_points_are_setdiff1d():
    """The points kept by the screen: np.setdiff1d's array, dtype included."""
    from calib.static.identify import _kept_points

    rng = np.random.default_rng(2)
    for n in (0, 1, 5, 108, 30000):
        for k in (0, 1, 3, min(n, 40)):
            excl = [int(i) for i in rng.integers(0, max(n, 1), k)] if n else []
            assert _bits(_kept_points(n, excl), np.setdiff1d(np.arange(n), excl))


def test_calibrate_runs_on_one_blas_thread_throughout(monkeypatch, tmp_path):
    """`calbench calibrate` holds BLAS at the fits' thread count while it reads and writes."""
    threadpoolctl = pytest.importorskip("threadpoolctl")
    import calib.io
    from bench.cli.main import main
    from bench.examples import A4_EXAMPLE_DIR

    seen = []
    read = calib.io.read_measurements

    def reading(*a, **k):
        seen.append([i["num_threads"] for i in threadpoolctl.threadpool_info()])
        return read(*a, **k)

    monkeypatch.setattr(calib.io, "read_measurements", reading)
    ex = A4_EXAMPLE_DIR
    argv = ["calibrate", str(ex / "model.toml"), str(ex / "data.csv")]
    with threadpoolctl.threadpool_limits(2, user_api="blas"):
        assert main([*argv, "--out", str(tmp_path / "r.json"), "--quiet"]) == 0
    assert seen and all(t == [1] * len(t) for t in seen)


def test_calibrate_imports_no_numpy_ma(tmp_path):
    """`calbench calibrate` on the example (held-out file too) never imports numpy.ma."""
    import subprocess
    import sys
    from pathlib import Path

    from bench.examples import A4_EXAMPLE_DIR as ex

    argv = ["calbench", "calibrate", str(ex / "model.toml"), str(ex / "data.csv")]
    argv += ["--out", str(tmp_path / "r.json"), "--holdout", str(ex / "holdout.csv"), "--quiet"]
    code = (
        f"import sys\nsys.argv = {argv!r}\nfrom bench.cli.main import main\nrc = main()\n"
        "print(sorted(m for m in sys.modules if m.split('.')[:2] == ['numpy', 'ma']))\n"
        "sys.exit(rc)\n"
    )
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=root, check=True
    )
    assert out.stdout.strip().splitlines()[-1] == "[]"


def _old_plain_body(body: str, k: int) -> bool:
    """The pattern ``_numeric_set`` checked the body with before (main bc02cd1), verbatim."""
    cell = rf"[0-9eE+.\-]{{1,{17}}}"
    line = r"[^,\n]*,[^,\n]*" + ("," + cell) * k
    return re.fullmatch(rf"(?:{line}\n)*{line}\n?", body) is not None


@pytest.mark.parametrize("k", [1, 4, 7])
def test_plain_cells_accept_what_the_pattern_accepted(k):
    """Comma positions and deleted bytes: the pattern's verdict on every body, the same labels."""
    import calib.io.measurements_csv as mcsv

    rng = np.random.default_rng(k)
    plain = list("0123456789eE+.-")
    other = [*"abxinfINF_ /:;'\"()!?#\t", "\x00", "\x7f"]
    labels = list("ab019eE+-._XY")
    accepted = 0
    for trial in range(800):
        n = int(rng.integers(1, 6))
        rows = []
        for _ in range(n):
            cells = ["".join(rng.choice(labels, rng.integers(0, 4))) for _ in range(2)]
            for _ in range(k):
                size = int(
                    rng.choice(
                        [0, 1, 2, 5, 16, 17, 18, 19],
                        p=[2, 25, 25, 25, 10, 8, 3, 2] / np.float64(100),
                    )
                )
                chars = rng.choice(plain, size)
                if rng.random() < 0.05 and size:
                    chars[rng.integers(size)] = rng.choice(other)
                cells.append("".join(chars))
            if rng.random() < 0.05:  # a cell more or less on this line
                cells = cells[:-1] if rng.random() < 0.5 else [*cells, "1"]
            rows.append(",".join(cells))
        body = "\n".join(rows) + ("\n" if trial % 2 else "")
        old = _old_plain_body(body, k)
        got = mcsv._plain_cells(body, n, k)
        assert (got is not None) == old, repr(body)
        if old:
            accepted += 1
            assert got == (
                tuple(r.split(",")[0] for r in rows),
                tuple(r.split(",")[1] for r in rows),
            )
    assert 20 < accepted < 780  # both verdicts were tried
    # a cell more on one line and one less on the next: the right number of commas in all
    body = "a,b" + ",1" * (k + 1) + "\nc,d" + ",1" * (k - 1) + "\n"
    assert not _old_plain_body(body, k) and mcsv._plain_cells(body, 2, k) is None


def test_frames_at_is_the_two_index_gather():
    """frames_at: T_world_slot[slot, posture], layout included, one slot or several."""
    from calib.kinematics.chain import frames_at

    _model, frames, rng = _case("RPRPRR poly sites", N=50)
    T = frames.T_world_slot
    q = rng.integers(0, 50, 200)
    for slot in (np.full(200, 3), rng.integers(0, T.shape[0], 200), np.full(200, T.shape[0] - 1)):
        assert _bits(frames_at(T, slot, q), T[slot, q])
        assert frames_at(T, slot, q).strides == T[slot, q].strides
    empty = np.zeros(0, dtype=int)
    assert _bits(frames_at(T, empty, empty), T[empty, empty])


def test_row_kinds_are_the_listed_ones():
    """The problem's row kinds: the list it was built from, position and attitude rows."""
    from calib.static.base import fit_problem
    from tests.models import a4_perturbed

    rng = np.random.default_rng(4)
    model = a4_perturbed(rng)
    names = [s.name for s in model.sites]
    from calib.static.measurements import MeasurementSet

    n = 6 * len(names)
    pos, att = rng.standard_normal((n, 3)), rng.standard_normal((n, 3))
    pos[::4], att[1::4] = np.nan, np.nan
    V = np.repeat(rng.uniform(-100, 100, (6, model.n_joints)), len(names), axis=0)
    posture = tuple(str(i // len(names)) for i in range(n))
    data = MeasurementSet(posture, tuple(names) * 6, V, pos, attitude=att)
    for form, akinds in (("euler", ["phi1", "phi2", "phi3"]), ("matrix", None)):
        prob = fit_problem(model, data, (0,), attitude_form=form)
        pp, ap = prob._pos_points, prob._att_points
        akinds = akinds or [f"R{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)]
        want = np.array(["r1", "r2", "r3"] * len(pp) + akinds * len(ap), dtype=object)
        assert prob.rows.kind.dtype == want.dtype and list(prob.rows.kind) == list(want)


def _old_row_verdict(pos: np.ndarray, att: np.ndarray) -> str | None:
    """MeasurementSet's position and attitude row checks before (main bc02cd1), verbatim."""
    for name, arr in (("position", pos), ("attitude", att)):
        partial = np.isnan(arr).any(axis=1) & ~np.isnan(arr).all(axis=1)
        if partial.any() or np.isinf(arr).any():
            return f"{name}: each row must be three finite numbers or absent"
    if np.any(np.isnan(pos).all(axis=1) & np.isnan(att).all(axis=1)):
        return "every point needs a position or an attitude"
    return None


def test_row_checks_give_the_old_verdicts():
    """Finite, absent, partial, infinite and missing rows: the messages of the row-wise checks."""
    from calib.static.measurements import MeasurementSet

    rng = np.random.default_rng(11)
    seen = set()
    for _trial in range(400):
        n = int(rng.integers(0, 6))
        arrays = []
        for _ in range(2):
            a = rng.standard_normal((n, 3))
            kind = rng.integers(0, 5)
            if kind == 1:  # absent everywhere
                a[:] = np.nan
            elif kind >= 2 and n:  # a row absent, partly absent or infinite
                r = rng.integers(0, n)
                a[r, : rng.integers(1, 4)] = [np.nan, np.inf, -np.inf][kind - 2]
            arrays.append(a)
        pos, att = arrays
        want = _old_row_verdict(pos, att)
        seen.add(want)
        try:
            MeasurementSet(tuple(map(str, range(n))), ("s",) * n, np.zeros((n, 2)), pos, att)
            got = None
        except ValueError as e:
            got = str(e)
        assert got == want, (pos, att)
    assert len(seen) == 4  # every verdict was reached
