"""Compliance terms as parameters (docs/compliance.md): numbering, tau, Jacobian, files.

References are independent of the code under test: MuJoCo's own generalized
forces and static equilibrium of the lab's compliant joints (bench), central
differences of the residuals, and the rigid chain for models without terms.
"""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from bench.robot.a4 import a4_nominal, a4_posture_plan, a4_random_postures
from bench.robot.compliance import A4_STATIC_COMPLIANCE, compliant_dofs
from bench.robot.masses import a4_mass_table, compliance_truth, mass_table
from bench.robot.mjcf import joint_qpos_addresses
from bench.static.lab import Load, StaticLab
from bench.static.synthetic import perturb
from calib.errors import CalibInputError
from calib.io import model_to_toml, read_measurements, read_model, write_measurements
from calib.kinematics.chain import chain_frames
from calib.kinematics.compliance import generalized_forces, loaded_frames
from calib.kinematics.model import ComplianceTerm, RobotModel
from calib.kinematics.numbering import COMPLIANCE_OFFSET
from calib.static.base import select_base
from calib.static.measurements import MeasurementSet
from calib.static.residuals import Problem
from calib.static.selection import parse_selection

IN = 0.0254
G = np.array([0.0, 0.0, -9.81])
#: every shape/theta0 parameter a lab joint or a drive could deflect, and some more
TARGETS = ("a1", "b1", "alpha1", "beta1", "gamma1", "alpha2", "beta2", "gamma2", "beta3")
TARGETS += ("theta03", "alpha4", "theta04", "c5")


def _loaded(model: RobotModel, V: np.ndarray, force, point=(0.0, 0.0, 0.0), gravity=G, att=False):
    """Points at every site of every posture, declaring gravity and a force per posture."""
    sites = [s.name for s in model.sites]
    N, k = len(V), len(sites)
    F = np.repeat(np.broadcast_to(force, (N, 3)), k, axis=0)
    return MeasurementSet(
        tuple(str(q) for q in range(N) for _ in sites),
        tuple(sites) * N,
        np.repeat(V, k, axis=0),
        np.zeros((N * k, 3)),
        np.zeros((N * k, 3)) if att else None,
        gravity=np.tile(gravity, (N * k, 1)),
        force=F,
        force_point=np.tile(point, (N * k, 1)),
    )


def _compliant(model: RobotModel, values: dict[str, float]) -> RobotModel:
    terms = tuple(ComplianceTerm(p, c) for p, c in values.items())
    return replace(model, masses=a4_mass_table(), compliance=terms)


# -- numbering and selection ------------------------------------------------------------------


def _bare_lab(seed: int):
    """A perturbed A4 in a lab without servos or warm-up (compliance and gravity only)."""
    nominal = a4_nominal()
    rng = np.random.default_rng(seed)
    truth = perturb(nominal, rng)
    return rng, truth, StaticLab(truth, nominal, servo=None, warmup=None)


def test_compliance_terms_are_numbered_by_name_and_selectable_like_any_parameter():
    m = _compliant(a4_nominal(), {"alpha2": 0.0, "theta03": 0.0, "a1": 0.0})
    rigid = a4_nominal()
    # nothing of the rigid model moves: the terms come last, numbered from their target
    assert m.parameter_names[: len(rigid.parameters)] == rigid.parameter_names
    assert [p.number for p in m.parameters[: len(rigid.parameters)]] == [
        p.number for p in rigid.parameters
    ]
    c = {p.name: p for p in m.parameters if p.kind == "compliance"}
    assert set(c) == {"C_alpha2", "C_theta03", "C_a1"}
    for name, p in c.items():
        assert p.number == COMPLIANCE_OFFSET + m.parameter(p.target).number
        assert m.parameter(p.number) is p and m.parameter(name) is p
    assert c["C_alpha2"].number == 10010 and c["C_theta03"].number == 10045
    assert m.unit_labels()[c["C_alpha2"].index] == "deg/(N m)"
    assert m.unit_labels()[c["C_theta03"].index] == "in/N"
    idx = parse_selection(m, "1-3,10010,C_theta03")
    assert [m.parameters[i].name for i in idx] == ["a1", "b1", "c1", "C_alpha2", "C_theta03"]
    assert [m.parameters[i].name for i in parse_selection(m, "10001-10045")] == [
        "C_alpha2",
        "C_theta03",
        "C_a1",
    ]
    v = m.vector()
    v[c["C_alpha2"].index] = 2.5e-5
    assert m.with_vector(v).compliance[0].value == 2.5e-5


def test_a_compliance_term_needs_a_shape_or_theta0_parameter():
    with pytest.raises(ValueError, match=r"'k2'.*shape or theta0"):
        _compliant(a4_nominal(), {"k2": 0.0})
    with pytest.raises(ValueError, match="one compliance term"):
        replace(a4_nominal(), compliance=(ComplianceTerm("a1"), ComplianceTerm("a1")))


def test_without_terms_a_declared_load_changes_nothing_bit_for_bit():
    # default OFF: a rigid model ignores the declared load; results are those of the plain chain
    m = a4_nominal()
    V = m.readings_for(a4_posture_plan()[:6])
    data = _loaded(m, V, (22.0, 3.0, -1.0))
    plain = replace(data, gravity=None, force=None, force_point=None)
    est = tuple(range(len(m.parameters)))
    a, b = Problem(m, data, est), Problem(m, plain, est)
    x = a.initial() * (1 + 1e-3)
    for u, v in zip(a.residuals_and_jacobian(x), b.residuals_and_jacobian(x), strict=True):
        assert np.array_equal(u, v)


# -- tau: virtual work against MuJoCo ---------------------------------------------------------


def test_tau_is_mujocos_generalized_force_on_the_labs_compliant_joints():
    # gravity on the MJCF's masses and a force at a point of the end effector, on every compliant
    # joint of the lab: MuJoCo's -qfrc_bias + mj_applyFT at the joints' zero (rounding only)
    rng, truth, lab = _bare_lab(3)
    mj = lab.mujoco_model(truth)
    d = mujoco.MjData(mj)
    dofs = compliant_dofs(mj, lab.compliance)
    adr = joint_qpos_addresses(mj, 4)
    ee = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, "ee")
    theta = a4_random_postures(rng, 6)
    F, point = np.array([22.0, -5.0, 3.0]), np.array([0.01, 0.02, -0.03])
    model = replace(
        truth,
        masses=mass_table(mj, 4),
        compliance=tuple(ComplianceTerm(cj.parameter) for cj in lab.compliance),
    )
    N = len(theta)
    tau = generalized_forces(
        model,
        truth.readings_for(theta),
        np.tile(mj.opt.gravity, (N, 1)),
        np.tile(F, (N, 1)),
        np.tile(point, (N, 1)),
    )
    for q, th in enumerate(theta):
        d.qpos[:] = mj.qpos0
        d.qpos[adr] = th
        d.qvel[:] = 0.0
        mujoco.mj_forward(mj, d)
        applied = np.zeros(mj.nv)
        R = d.xmat[ee].reshape(3, 3)
        mujoco.mj_applyFT(mj, d, F, np.zeros(3), d.xpos[ee] + R @ point, ee, applied)
        ref = (-d.qfrc_bias + applied)[dofs]
        assert np.max(np.abs(tau[q] - ref)) <= 1e-12 * np.max(np.abs(ref))


def test_first_order_deflection_matches_the_labs_static_equilibrium():
    # the lab's equilibrium deflects every compliant joint by tau / k exactly (Newton to 1e-10);
    # calib's first-order model, tau at the undeflected pose, errs by the change of tau with the
    # deflection: second order, |delta|^2 times the reach
    rng, truth, lab = _bare_lab(5)
    V = lab.command(a4_random_postures(rng, 12))
    load = Load(np.array([22.24, 0.0, 0.0]), np.array([0.0, 0.0, 0.01]))
    p_lab = lab.site_positions(truth, V, rng, load=load, noise=False)
    C = compliance_truth(lab.compliance)
    m = _compliant(truth, {name[2:]: c for name, c in C.items()})
    N = len(V)
    g, F, P = np.tile(G, (N, 1)), np.tile(load.force, (N, 1)), np.tile(load.point, (N, 1))
    xyz = np.array([s.xyz for s in m.sites])

    def sites(T):
        return np.einsum("qij,kj->qki", T[:, :3, :3], xyz) + T[:, :3, 3][:, None]

    p_c = sites(loaded_frames(m, V, g, F, P).T_world_slot[5])
    p_r = sites(chain_frames(truth, V).T_world_slot[5])
    delta = np.abs(generalized_forces(m, V, g, F, P) * np.array(list(C.values()))).max()
    reach = np.linalg.norm(p_r, axis=-1).max()
    assert np.abs(p_lab - p_r).max() > 0.005 * IN  # the load deflects the CRD visibly
    assert np.abs(p_lab - p_c).max() <= 10 * delta**2 * reach


# -- exact Jacobian -----------------------------------------------------------------------------


@pytest.mark.parametrize("form", ["euler", "matrix"])
def test_exact_jacobian_of_every_parameter_matches_central_differences(form):
    # C large enough that the deflections (1e-3..1e-2 rad) move the axes of later parameters:
    # the per-posture twists, not the nominal ones, are what the columns must use
    m = _compliant(a4_nominal(), {p: 1e-4 for p in TARGETS})
    V = m.readings_for(a4_posture_plan()[:8])
    force = np.random.default_rng(1).normal(size=(len(V), 3)) * 20
    data = _loaded(m, V, force, point=(0.01, 0.02, 0.03), att=True)
    pr = Problem(m, data, tuple(range(len(m.parameters))), attitude_form=form)
    x = pr.initial()
    _, X = pr.residuals_and_jacobian(x)
    Xn = pr.numeric_jacobian(x)
    scale = np.abs(Xn).max(axis=0)
    # central differences at cbrt(eps) steps: truncation and rounding ~ eps^(2/3) = 4e-11
    assert np.all(np.abs(X - Xn).max(axis=0) <= 1e-8 * scale)
    assert np.all(scale[[p.index for p in m.parameters if p.kind == "compliance"]] > 0)


# -- identifiability ----------------------------------------------------------------------------


def test_a_constant_load_leaves_a_compliance_indistinguishable_from_its_offset():
    # without gravity and with one force for every posture, the pedestal's x slide carries the
    # same tau everywhere: C_a1 tau is a constant a1, which the base set keeps; a varying force
    # separates them
    m = _compliant(a4_nominal(), {"a1": 0.0})
    V = m.readings_for(a4_posture_plan())
    for force, separable in (((22.0, 0.0, 0.0), False), (None, True)):
        if force is None:
            force = np.random.default_rng(2).normal(size=(len(V), 3)) * 20
        data = _loaded(m, V, force, gravity=(0.0, 0.0, 0.0))
        sel = select_base(m, data)
        chosen = {m.parameters[i].name for i in sel.indices}
        assert ("C_a1" in chosen) is separable
        assert "a1" in chosen
        groups = [g.names for g in sel.groups if "C_a1" in g.names]
        if separable:
            assert groups == []
        else:  # reported: fixed, in one redundancy group with a1 (one direction unseen)
            assert "C_a1" in sel.fixed
            assert len(groups) == 1 and "a1" in groups[0]
    # no load declared: the term has no effect at all, and says so
    sel = select_base(m, replace(data, force=None, gravity=None, force_point=None))
    assert "C_a1" in sel.fixed
    assert [g.no_effect for g in sel.groups if g.names == ("C_a1",)] == [True]


def test_gravity_declared_without_a_mass_table_is_refused():
    m = replace(a4_nominal(), compliance=(ComplianceTerm("beta1"),))
    V = m.readings_for(a4_posture_plan()[:4])
    with pytest.raises(ValueError, match="no mass table"):
        Problem(m, _loaded(m, V, (0.0, 0.0, 0.0)), (0,))


# -- files --------------------------------------------------------------------------------------


def test_model_file_round_trips_the_mass_table_and_the_terms_bit_for_bit(tmp_path):
    m = _compliant(a4_nominal(), {"alpha1": 1 / 8e4, "theta03": 3e-7})
    path = tmp_path / "m.toml"
    path.write_text(model_to_toml(m))
    r = read_model(path)
    assert np.array_equal(r.vector(), m.vector()) and r.parameter_names == m.parameter_names
    for a, b in zip(r.masses, m.masses, strict=True):
        assert a.slot == b.slot and a.mass == b.mass and np.array_equal(a.com, b.com)
    assert "[[mass]]" not in model_to_toml(a4_nominal())  # rigid models write what they did
    text = path.read_text()
    for bad, match in (
        (
            text.replace("slot = 5", "slot = 9"),
            r"m\.toml:\d+: \[\[mass\]\] table 5, slot: expected a slot",
        ),
        (text.replace("alpha1 =", "k1 ="), r"m\.toml:\d+: \[compliance\]: expected the name"),
        (text.replace("mass = 0.35", "mass = -1"), r"m\.toml:\d+: \[\[mass\]\] table 5, mass"),
        (
            text.replace("[compliance]", "[compliance]\nalpha2 = 1e9"),
            r"m\.toml:\d+: \[compliance\], alpha2: expected at most 1",
        ),
    ):
        path.write_text(bad)
        with pytest.raises(CalibInputError, match=match):
            read_model(path)


def test_measurement_file_round_trips_the_declared_load_and_names_bad_lines(tmp_path):
    m = a4_nominal()
    V = np.round(m.readings_for(a4_posture_plan()[:3]))
    data = _loaded(m, V, np.array([[22.24, 0, 0], [0, 1.5, 0], [0, 0, 0.0]]), point=(0.01, 0, 0))
    path = tmp_path / "d.csv"
    write_measurements(data, m, path)
    r = read_measurements(path, m)
    for f in ("gravity", "force", "force_point", "readings"):
        assert np.array_equal(getattr(r, f), getattr(data, f)), f
    lines = path.read_text().splitlines()
    assert lines[0].endswith(",gx,gy,gz,fx,fy,fz,fpx,fpy,fpz")
    bad = [*lines[:2], lines[2].replace(",22.24,", ",22.25,"), *lines[3:]]
    path.write_text("\n".join(bad) + "\n")
    with pytest.raises(
        CalibInputError, match=r"d\.csv:3: posture '0': fx, fy, fz differ from line 2"
    ):
        read_measurements(path, m)
    cut = [lines[0].replace(",fpz", "")] + [line.rsplit(",", 1)[0] for line in lines[1:]]
    path.write_text("\n".join(cut) + "\n")
    with pytest.raises(CalibInputError, match=r"d\.csv:1: columns fpx, fpy, fpz go together"):
        read_measurements(path, m)
    plain = replace(data, gravity=None, force=None, force_point=None)
    write_measurements(plain, m, path)
    assert "fx" not in path.read_text().splitlines()[0]


def test_a4_mass_table_is_what_mujoco_compiles_for_the_lab():
    # the masses ride with the bodies whatever the geometry: the lab's compiled model of a
    # perturbed truth has the table of the MJCF
    nominal = a4_nominal()
    lab = StaticLab(perturb(nominal, np.random.default_rng(4)), nominal)
    lab_table = mass_table(lab.mujoco_model(lab.truth), 4)
    for a, b in zip(a4_mass_table(), lab_table, strict=True):
        assert a.slot == b.slot and a.mass == b.mass > 0 and np.array_equal(a.com, b.com)
    assert set(compliance_truth(A4_STATIC_COMPLIANCE)) == {
        f"C_{cj.parameter}" for cj in A4_STATIC_COMPLIANCE
    }


def test_posture_table_round_trips_the_declared_load(tmp_path):
    from calib.io import read_measurement_table, write_measurement_table

    m = a4_nominal()
    V = np.round(m.readings_for(a4_posture_plan()[:3]))
    force = np.array([[22.24, 0, 0], [0, 1.5, 0], [0, 0, 0.0]])
    data = _loaded(m, V, force, point=(0.01, 0, 0))
    path = tmp_path / "t.csv"
    write_measurement_table(data, m, path)
    assert path.read_text().splitlines()[0].endswith(",fpx,fpy,fpz")
    for r in (read_measurement_table(path, m), read_measurements(path, m)):
        for f in ("gravity", "force", "force_point", "readings", "position"):
            assert np.array_equal(getattr(r, f), getattr(data, f)), f


def test_a_subset_keeps_the_declared_load_of_its_points():
    # the outlier screen refits on a subset: the load must go with its points
    m = a4_nominal()
    V = m.readings_for(a4_posture_plan()[:3])
    force = np.array([[1.0, 2, 3], [4, 5, 6], [7, 8, 9.0]])
    data = _loaded(m, V, force, point=(0.01, 0.02, 0.03))
    keep = np.array([False, True, True] * 3)
    sub = data.subset(keep)
    for f in ("gravity", "force", "force_point"):
        assert np.array_equal(getattr(sub, f), getattr(data, f)[keep]), f
    assert np.array_equal(sub.posture_loads()[1], force)


def test_tau_of_a_compliant_model_is_taken_where_its_compliance_puts_the_chain():
    # with C = 1 / k of the lab, tau is iterated to the deflected chain: it is its own fixed
    # point, and closer to the lab's spring forces k q at MuJoCo's equilibrium than the
    # first-order tau of the undeflected chain
    from bench.robot.statics import static_equilibrium
    from calib.kinematics.compliance import compliant_chain

    rng, truth, lab = _bare_lab(5)
    mj = lab.mujoco_model(truth)
    d = mujoco.MjData(mj)
    dofs, adr = compliant_dofs(mj, lab.compliance), joint_qpos_addresses(mj, 4)
    ee = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, "ee")
    theta = a4_random_postures(rng, 6)
    force = np.array([22.24, 0.0, 0.0])
    k = np.array([cj.stiffness for cj in lab.compliance])
    m = _compliant(truth, {name[2:]: c for name, c in compliance_truth(lab.compliance).items()})
    V = truth.readings_for(theta)
    N = len(V)
    loads = (np.tile(mj.opt.gravity, (N, 1)), np.tile(force, (N, 1)), np.zeros((N, 3)))
    first = generalized_forces(m, V, *loads)
    hook = compliant_chain(m, V, *loads)
    assert hook is not None
    frames = hook.frames(m, V)
    again = generalized_forces(m, V, *loads, frames=frames, twists=hook.twists(m, frames))
    assert np.max(np.abs(again - hook.tau)) <= 1e-12 * np.max(np.abs(hook.tau))
    err_first, err_iter = [], []
    for q, th in enumerate(theta):
        qpos = mj.qpos0.copy()
        qpos[adr] = th
        eq = static_equilibrium(mj, d, qpos, dofs, force=force, point_body=(np.zeros(3), ee))
        ref = k * eq.deflection
        err_first.append(np.max(np.abs(first[q] - ref)))
        err_iter.append(np.max(np.abs(hook.tau[q] - ref)))
    assert max(err_iter) < max(err_first)
