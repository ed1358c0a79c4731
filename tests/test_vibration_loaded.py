"""The vibration posture's linearization (calib.vibration.loaded) against the MuJoCo rig.

- the gravity-tilt term against the rig's exact linearized accelerometer FRF
  (MuJoCo's own sensor, through ``mjd_transitionFD``);
- the Jacobian at the sagged posture against ``mj_jacSite`` at the rig's static
  equilibrium, with the lab's true geometry and compliance;
- the decomposition with the per-line Jacobian: algebra, sandwich, and the bias
  against the lab's truth that the sag and the tilt remove.
"""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from bench.dynamics import A4_VIBRATION_COMPLIANCE, frequency_states
from bench.robot.a4 import a4_nominal, a4_posture_plan
from bench.robot.masses import with_true_compliance
from bench.vibration.calibration import (
    parameter_truth,
    posture_jacobians,
    site_rotation,
    truth_parameter,
)
from bench.vibration.experiments import COLLECTION_POSTURES
from bench.vibration.rig import EE_ACCELEROMETER, build_rig
from bench.vibration.session import PostureRecord
from bench.vibration.shaker_test import linear_model
from calib.kinematics.compliance import compliant_chain
from calib.vibration.decompose import decompose
from calib.vibration.loaded import gravity_tilt, line_jacobians
from calib.vibration.postures import matrix_weighted_truth
from tests.rig_jacobians import equilibrium_site_jacobian

COMPLETE = tuple(
    dict.fromkeys(
        [c.parameter for c in A4_VIBRATION_COMPLIANCE] + [f"theta0{i}" for i in range(1, 5)]
    )
)


def compliant_truth(robot):
    """``robot`` with the lab's compliance as terms (``C = 1 / k``) and the A4's mass table."""
    return with_true_compliance(robot, A4_VIBRATION_COMPLIANCE)


def rig_site_jacobians(rig, names):
    """``mj_jacSite`` of the accelerometer site at the rig's equilibrium, per parameter."""
    m = rig.model
    jp, jr, d, sid = equilibrium_site_jacobian(rig)
    P, R = np.zeros((3, len(names))), np.zeros((3, len(names)))
    arm = np.zeros(len(names))  # |site - joint anchor| of the parameter's (last) joint [m]
    for j in range(m.njnt):
        p = truth_parameter(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or "")
        if p in names:
            P[:, names.index(p)] += jp[:, m.jnt_dofadr[j]]
            R[:, names.index(p)] += jr[:, m.jnt_dofadr[j]]
            arm[names.index(p)] = np.linalg.norm(d.site_xpos[sid] - d.xanchor[j])
    return jp, jr, d, P, R, arm


@pytest.fixture(scope="module")
def rig5():
    robot = a4_nominal()
    return robot, build_rig(
        robot, a4_posture_plan()[4], accelerometers=EE_ACCELEROMETER, mujoco_accelerometer=True
    )


# -- the gravity tilt ------------------------------------------------------------------------


def test_gravity_tilt_matches_the_rigs_exact_linearized_accelerometer(rig5):
    """MuJoCo's accelerometer reads ``R^T (a + dphi x g)``: the world inertance is ``a - T q``.

    The exact FRF of the linearized rig (``C (zI - A)^-1 B + D``, the accelerometer
    rows of ``mjd_transitionFD``) rotated to the world equals ``Jp qacc(w)`` minus
    ``gravity_tilt(Jr) q(w)``, with ``qacc(w)`` the linearized acceleration of the
    same state response (central differences of ``mj_forward``'s ``qacc``). Hence
    the receptance ``x + T q / w^2`` of :func:`line_jacobians`.
    """
    _, rig = rig5
    lin = linear_model(rig)
    jp, jr, d, _, _, _ = rig_site_jacobians(rig, COMPLETE)
    m, nv = rig.model, rig.model.nv
    R0 = d.site_xmat[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee")].reshape(3, 3)
    f = np.array([2.0, 4.0, 6.0, 12.0, 30.0, 80.0])
    X = frequency_states(lin, f, rig.shaker_index)
    rows = rig.mujoco_accel_rows
    H = R0 @ (lin.C[rows] @ X.T + lin.D[rows, rig.shaker_index][:, None])

    # linearized qacc: d qacc / d (q, v, u) by central differences at the equilibrium
    def qacc(dq, dv, du):
        e = mujoco.MjData(m)
        e.qpos[:], e.qvel[:], e.ctrl[:] = rig.qpos, dv, rig.ctrl
        e.ctrl[rig.shaker_index] += du
        mujoco.mj_integratePos(m, e.qpos, dq, 1.0)
        mujoco.mj_forward(m, e)
        return e.qacc.copy()

    h, z = 1e-6, np.zeros(nv)
    eye = np.eye(nv)
    Aq = np.stack([(qacc(h * eye[k], z, 0) - qacc(-h * eye[k], z, 0)) / (2 * h) for k in range(nv)])
    Av = np.stack([(qacc(z, h * eye[k], 0) - qacc(z, -h * eye[k], 0)) / (2 * h) for k in range(nv)])
    b = (qacc(z, z, h) - qacc(z, z, -h)) / (2 * h)
    q, v = X[:, :nv], X[:, nv:]
    acc = jp @ (q @ Aq + v @ Av + b).T  # (3, F)
    T = gravity_tilt(jr, m.opt.gravity)
    tilt = T @ q.T
    scale = np.linalg.norm(H, axis=0)
    err = np.linalg.norm(H - (acc - tilt), axis=0) / scale
    # central differences at 1e-6 (ours and mjd_transitionFD's): 1e-6 of the reading
    assert err.max() < 1e-5, err
    # the term matters where the shaker is slow: dropped or of the other sign it is off
    for wrong in (acc, acc + tilt):
        bad = np.linalg.norm(H - wrong, axis=0) / scale
        assert bad[:3].min() > 100 * err.max(), bad
    # the receptance's Jacobian: x + T q / w^2 (line_jacobians), the accelerometer's
    # reading over -w^2 where the acceleration is -w^2 x
    w2 = (2 * np.pi * f) ** 2
    Xl = line_jacobians(jp, T, f)  # (F, 3, nv)
    rec = np.einsum("fij,fj->if", Xl, q)
    np.testing.assert_allclose(rec, (-w2 * (jp @ q.T) - tilt) / -w2, rtol=1e-12, atol=0)


# -- the sagged Jacobian ---------------------------------------------------------------------


def test_sagged_jacobian_matches_mj_jacsite_at_the_labs_equilibrium():
    """The true geometry with the true compliance gives the rig's Jacobian where it sags.

    Each parameter's column is compared with the rig's joint column at its static
    equilibrium under gravity (``mj_jacSite``, summed over the lab joints that
    change the parameter). Tolerance per column: 2e-4 (second order in the
    deflections, and the load cell's 30 g the static model does not carry) plus,
    for a shape parameter, twice the other hinge deflections of its slot: the
    lab's joints of a slot act one after the other about body axes, calib's
    ``alpha beta gamma`` compose as ``Rz Ry Rx`` (docs/compliance.md), so an axis
    differs to first order in them, times the lever ``|site - axis| / |column|``
    for a rotation; an attitude column (the tilt term's) by those deflections
    alone. The nominal, unsagged Jacobian is off by far more (0.2-2 %).
    """
    robot = a4_nominal()
    model = compliant_truth(robot)
    g = np.array([0.0, 0.0, -9.81])
    worst_sag, worst_nominal = 0.0, 0.0
    for k in (5, 19, 31):
        theta = a4_posture_plan()[k - 1]
        rig = build_rig(robot, theta, accelerometers=EE_ACCELEROMETER)
        np.testing.assert_allclose(rig.model.opt.gravity, g)
        _, _, _, P, Rr, arm = rig_site_jacobians(rig, COMPLETE)
        J, T, J0 = posture_jacobians(model, theta, COMPLETE, g)
        # each term's deflection C tau where the model sags
        V = model.readings_for(theta[None])
        hook = compliant_chain(model, V, g[None], np.zeros((1, 3)), np.zeros((1, 3)))
        delta = hook.tau[0] * model.vector()[hook.terms]
        defl = {model.parameters[t].name: abs(x) for t, x in zip(hook.targets, delta, strict=True)}
        norm = np.linalg.norm(P, axis=0)
        tol, axis_tol = np.full(len(COMPLETE), 2e-4), np.full(len(COMPLETE), 2e-4)
        for j, name in enumerate(COMPLETE):
            p = model.parameter(name)
            if p.kind != "shape":
                continue
            others = sum(
                defl.get(q.name, 0.0)
                for q in model.parameters
                if q.kind == "shape" and q.slot == p.slot and q.component >= 3 and q.name != name
            )
            tol[j] += 2 * others * (arm[j] / norm[j] if p.component >= 3 else 1.0)
            axis_tol[j] += 2 * others
        err = np.linalg.norm(J - P, axis=0) / norm
        assert np.all(err < tol), {n: (e, t) for n, e, t in zip(COMPLETE, err, tol, strict=True)}
        # the tilt term from the attitude rows: the rig's own rotation columns (|g x du| <= g |du|)
        tilt_err = np.linalg.norm(T - gravity_tilt(Rr, g), axis=0)
        assert np.all(tilt_err < 9.81 * axis_tol), tilt_err / (9.81 * axis_tol)
        nominal = np.linalg.norm(J0 - P, axis=0) / norm
        tight = tol < 1e-3
        worst_sag = max(worst_sag, float((err / tol)[tight].max()))
        worst_nominal = max(worst_nominal, float((nominal / tol)[tight].max()))
    # the unsagged geometry would fail the same tolerance many times over
    assert worst_sag < 1 and worst_nominal > 10, (worst_sag, worst_nominal)


def sagged_true_geometry(robot, rig):
    """The lab's geometry where it sags, in calib's parameters, from MuJoCo's own frames.

    ``S_i(p) = X_(i-1)^-1 X_i J_i(theta_i)^-1`` with ``X`` the bodies' world frames
    at the rig's equilibrium (``link<i>``'s frame holds its compliant joints'
    deflection and its chain joint) and ``J_i`` the chain joint's motion along z;
    the chain joints' values are the readings' joint variables.
    """
    from calib.kinematics.transforms import euler_zyx_from_matrix

    m, n = rig.model, robot.n_joints
    d = mujoco.MjData(m)
    d.qpos[:] = rig.qpos
    mujoco.mj_kinematics(m, d)

    def frame(body):
        T = np.eye(4)
        if body != "world":
            b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body)
            T[:3, :3], T[:3, 3] = d.xmat[b].reshape(3, 3), d.xpos[b]
        return T

    shape, theta = robot.shape.copy(), np.zeros(n)
    bodies = ["world", *(f"link{i}" for i in range(1, n + 1)), "ee"]
    for i in range(1, n + 2):
        X = np.linalg.inv(frame(bodies[i - 1])) @ frame(bodies[i])
        if i <= n:
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"joint{i}")
            theta[i - 1] = t = d.qpos[m.jnt_qposadr[jid]]
            J = np.eye(4)
            if robot.joints[i - 1] == "R":
                J[:2, :2] = [[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]]
            else:
                J[2, 3] = t
            X = X @ np.linalg.inv(J)
        shape[i - 1] = np.concatenate([X[:3, 3], euler_zyx_from_matrix(X[:3, :3])])
    return replace(robot, shape=shape), theta


def test_parameter_map_makes_the_rigs_joint_columns_calibs_parameter_columns():
    """``mj_jacSite`` of every chain and compliant joint = calib's Jacobian x the map.

    At the rig's equilibrium under gravity, with a drawn true geometry (offsets in
    every slot), calib's Jacobian of the accelerometer site at the lab's sagged
    geometry (read from MuJoCo's frames, :func:`sagged_true_geometry`) times
    :func:`parameter_map` gives the rig's joint columns, position and attitude,
    to rounding (measured 5e-15 of the column). The map one joint per parameter
    (the truth before issue 11 item 4) is off by up to 1 % (the pedestal's y
    hinge, under the x hinge's 7 mrad sag); at the undeflected robot the map is
    one joint per parameter to rounding (the lab turns each axis so).
    """
    from bench.robot.compliance import parameter_of_joint
    from bench.static.synthetic import perturb
    from bench.vibration.calibration import parameter_map
    from calib.kinematics.model import Site
    from calib.vibration.loaded import loaded_site_jacobian

    robot = perturb(a4_nominal(), np.random.default_rng(0))
    names = tuple(
        p.name
        for p in robot.parameters
        if p.kind == "theta0" or (p.kind == "shape" and p.slot <= 4)
    )
    worst_identity = 0.0
    for k in (5, 31):
        rig = build_rig(robot, a4_posture_plan()[k - 1], accelerometers=EE_ACCELEROMETER)
        m = rig.model
        jp, jr, _, _, _, _ = rig_site_jacobians(rig, COMPLETE)
        sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee")
        sagged, theta = sagged_true_geometry(robot, rig)
        sagged = replace(sagged, sites=(Site("acc", robot.n_joints + 1, m.site_pos[sid].copy()),))
        J = loaded_site_jacobian(
            sagged, sagged.readings_for(theta[None]), "acc", params=names, gravity=np.zeros(3)
        )
        A = parameter_map(m, rig.qpos, names)
        ident = np.zeros_like(A)
        dofs = []
        for j in range(m.njnt):
            p = truth_parameter(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or "")
            if p is not None:
                dofs.append(m.jnt_dofadr[j])
                ident[m.jnt_dofadr[j], names.index(p)] = 1.0
        rig_cols = np.concatenate([jp[:, dofs], jr[:, dofs]])
        calib = np.concatenate([J.position[0], J.rotation[0]])
        scale = np.linalg.norm(rig_cols, axis=0)
        err = np.linalg.norm(calib @ A[dofs].T - rig_cols, axis=0) / scale
        assert err.max() < 1e-12, err
        wrong = np.linalg.norm(calib @ ident[dofs].T - rig_cols, axis=0) / scale
        worst_identity = max(worst_identity, float(wrong.max()))
        # undeflected: one joint per parameter, whatever the geometry's offsets
        rest = rig.qpos.copy()
        for j in range(m.njnt):
            if parameter_of_joint(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or ""):
                rest[m.jnt_qposadr[j]] = 0.0
        np.testing.assert_allclose(parameter_map(m, rest, names)[dofs], ident[dofs], atol=1e-12)
    assert worst_identity > 5e-3, worst_identity


# -- the decomposition with a Jacobian per line ----------------------------------------------


def test_decompose_with_tilt_solves_every_line_with_its_own_jacobian():
    """Exact recovery, the per-line least squares, and the sandwich of the same matrices."""
    rng = np.random.default_rng(3)
    n, m, F = 18, 4, 9
    X = rng.standard_normal((n, m))
    T = 40.0 * rng.standard_normal((n, m))
    f = np.linspace(2.0, 40.0, F)
    Xf = line_jacobians(X, T, f)
    beta = rng.standard_normal((m, F)) + 1j * rng.standard_normal((m, F))
    Y0 = np.einsum("fnm,mf->nf", Xf, beta)
    var = rng.uniform(0.5, 2.0, (n, F)) * 1e-4
    Y = Y0 + np.sqrt(var / 2) * (rng.standard_normal((n, F)) + 1j * rng.standard_normal((n, F)))
    W = rng.uniform(0.3, 1.0, (n, F))
    for w in (None, W[:, 0], W):
        exact = decompose(X, Y0, weights=w, tilt=T, freq_hz=f)
        np.testing.assert_allclose(exact.spectra, beta, rtol=1e-10, atol=1e-12)
        dec = decompose(X, Y, weights=w, tilt=T, freq_hz=f, noise=var)
        Wf = np.ones((n, F)) if w is None else np.broadcast_to(w.reshape(n, -1), (n, F))
        for k in range(F):
            sw = np.sqrt(Wf[:, k])
            P = np.linalg.pinv(sw[:, None] * Xf[k]) * sw[None, :]
            np.testing.assert_allclose(dec.spectra[:, k], P @ Y[:, k], rtol=1e-10)
            np.testing.assert_allclose(dec.std[:, k], np.sqrt(P**2 @ var[:, k]), rtol=1e-10)
            # the residual's expectation under the noise, with the same matrix
            Rk = np.eye(n) - Xf[k] @ P
            expect = np.sum(Wf[:, k] * (Rk**2 @ var[:, k]))
            ssq = np.sum(Wf[:, k] * np.abs(Y[:, k] - Xf[k] @ (P @ Y[:, k])) ** 2)
            np.testing.assert_allclose(dec.noise_ratio[k], ssq / expect, rtol=1e-9)
        # without the term the lines are solved with the wrong matrix
        off = decompose(X, Y0, weights=w)
        assert np.max(np.abs(off.spectra - beta)) > 1e-2
    # the matrix-weighted truth uses the same per-line matrices
    wt = matrix_weighted_truth([X[:9], X[9:]], [beta, beta], tilts=[T[:9], T[9:]], freq_hz=f)
    np.testing.assert_allclose(wt.spectra, beta, rtol=1e-10, atol=1e-12)


def exact_posture(robot, static_model, k, names, f):
    """A noise-free record of an ideal accelerometer on the linearized rig, and the truth.

    The receptance is the rig's own kinematics of its state response per newton of
    the load cell: ``Jp q + gravity_tilt(Jr) q / w^2`` with ``mj_jacSite`` at the
    equilibrium (the reading of an accelerometer that measures ``-w^2 x``; MuJoCo's,
    through the implicit integrator, adds a gain error, docs/decomposition.md).
    """
    theta = a4_posture_plan()[k - 1]
    rig = build_rig(robot, theta, accelerometers=EE_ACCELEROMETER)
    lin = linear_model(rig)
    jp, jr, _, _, _, _ = rig_site_jacobians(rig, names)
    X = frequency_states(lin, f, rig.shaker_index)
    Hf = rig.force_sign * (X @ lin.C[rig.force_row] + lin.D[rig.force_row, rig.shaker_index])
    q = X[:, : rig.model.nv] / Hf[:, None]
    w2 = (2 * np.pi * f) ** 2
    Y = jp @ q.T + gravity_tilt(jr, rig.model.opt.gravity) @ q.T / w2
    R0 = site_rotation(rig)
    H = R0.T @ (-w2 * Y)  # the site-frame inertance of that accelerometer
    J, T, J0 = posture_jacobians(static_model, theta, names, rig.model.opt.gravity)
    return PostureRecord(
        k,
        f,
        tuple(rig.accel_names),
        H,
        np.ones(H.shape),
        H,
        1,
        0,
        receptance=Y,
        jacobian=J,
        truth=parameter_truth(rig, lin, f, names),
        names=names,
        rotation=R0,
        tilt=T,
        structure=J0,
    )


def test_sag_and_tilt_remove_the_complete_decompositions_bias():
    """Exact FRFs, every compliance selected: the estimate against the lab's truth.

    A user whose static model is the truth (geometry and compliance) decomposes the
    exact receptances of the twelve postures. At the sagged posture with the gravity
    tilt the median error of the identifiable parameters is under 0.1 % of their
    spectra (energy over the lines, where the resonances weigh as they do in |z|),
    each under 0.5 %; with the Jacobian at the nominal posture (3x) or without
    the tilt (2x) the median is off by several times that. Identifiability is that
    of the rigid Jacobian: the groups stay named, though the sagged Jacobian has a
    higher numerical rank.
    """
    from bench.vibration.session_decomposition import decompose_session

    robot = a4_nominal()
    model = compliant_truth(robot)
    f = np.geomspace(3.0, 90.0, 24)
    recs = [exact_posture(robot, model, k, COMPLETE, f) for k in COLLECTION_POSTURES]

    def bias(rs, **kw):
        s = decompose_session(rs, COMPLETE, **kw)
        dec, tr = s.decomposition, s.truth.spectra
        rel = np.linalg.norm(dec.spectra - tr, axis=1) / np.linalg.norm(tr, axis=1)
        return dec, rel

    dec, sag = bias(recs, gravity_tilt=True)
    ident = dec.identifiable
    assert dec.identifiability.groups and ident.sum() >= 5
    assert np.median(dec.rank) > dec.identifiability.rank  # the sag lifts it formally
    _, no_tilt = bias(recs, gravity_tilt=False)
    _, nominal = bias([replace(r, jacobian=r.structure) for r in recs], gravity_tilt=True)
    # measured: 0.04-0.06 % for most, 0.15-0.27 % for gamma1 and a1 (the pedestal's
    # hinges compose in another order in the lab); nominal 0.2-1.3 %, no tilt 0.03-0.3 %
    med = np.median(sag[ident])
    assert med < 1e-3 and np.all(sag[ident] < 5e-3), dict(zip(COMPLETE, sag, strict=True))
    assert np.median(no_tilt[ident]) > 2 * med, (no_tilt[ident], med)
    assert np.median(nominal[ident]) > 3 * med, (nominal[ident], med)


def ideal_accelerometer(rec, rig):
    """``rec`` with an accelerometer that reads ``-w^2 x`` (and the gravity tilt).

    The lab's accelerometer reads the simulated motion (docs/accelerometer.md), so
    the deterministic difference of the exact FRFs added to the noisy data is
    ~3e-8 now; it was 0.4-0.5 % with MuJoCo's accelerometer on the implicit
    integrator (the explicit acceleration). The noise is the test's own.
    """
    lin = linear_model(rig)
    jp, jr, _, _, _, _ = rig_site_jacobians(rig, rec.names)
    f = rec.freq_hz
    X = frequency_states(lin, f, rig.shaker_index)
    Hf = rig.force_sign * (X @ lin.C[rig.force_row] + lin.D[rig.force_row, rig.shaker_index])
    q = X[:, : rig.model.nv] / Hf[:, None]
    w2 = (2 * np.pi * f) ** 2
    ideal = jp @ q.T + gravity_tilt(jr, rig.model.opt.gravity) @ q.T / w2
    rows = rec.rows()
    exact = rec.rotation @ (rec.exact[rows] / -w2)
    shift = ideal - exact
    H = rec.exact.copy()
    H[rows] = rec.rotation.T @ (-w2 * ideal)
    return replace(rec, receptance=rec.receptance + shift, exact=H)


@pytest.mark.slow
def test_complete_decomposition_recovers_the_truth_within_its_standard_errors():
    """Twelve noisy shaker tests, every compliance selected: |z| against the lab's truth.

    With the rig's own Jacobian at its equilibrium (calib's Jacobian at the lab's
    sagged geometry, :func:`sagged_true_geometry`: the rig's joint columns through
    the parameter map), the gravity tilt and an accelerometer that reads the
    simulated motion, the rms |z| against the matrix-weighted truth of every
    identifiable parameter and combination is within the range of a correct
    estimator: the loop closes. With calib's sagged Jacobian of the true geometry
    and compliance (the sag to first order) it closes too, since the truth is in
    calib's parameters (docs/decomposition.md; before, the lab's hinge order left
    1.00-1.38), and the Jacobian at the nominal posture is at least twice as far.
    """
    from bench.report.complete import complete_json
    from bench.vibration.session import vibration_session
    from bench.vibration.session_decomposition import decompose_session
    from bench.vibration.shaker_test import Excitation

    robot = a4_nominal()
    model = compliant_truth(robot)
    exc = Excitation(period_s=4.0, n_periods=3, n_realizations=4)
    recs = vibration_session(
        robot,
        model,
        COLLECTION_POSTURES,
        exc,
        np.random.default_rng(5),
        names=COMPLETE,
        with_truth=True,
    )
    from calib.kinematics.model import Site
    from calib.vibration.loaded import loaded_site_jacobian

    oracle, sagged = [], []
    for r in recs:
        rig = build_rig(robot, a4_posture_plan()[r.posture - 1], accelerometers=EE_ACCELEROMETER)
        lab, theta = sagged_true_geometry(robot, rig)
        sid = mujoco.mj_name2id(rig.model, mujoco.mjtObj.mjOBJ_SITE, "ee")
        lab = replace(lab, sites=(Site("acc", robot.n_joints + 1, rig.model.site_pos[sid]),))
        J = loaded_site_jacobian(
            lab, lab.readings_for(theta[None]), "acc", params=COMPLETE, gravity=np.zeros(3)
        )
        ideal = ideal_accelerometer(r, rig)
        T = gravity_tilt(J.rotation[0], rig.model.opt.gravity)
        oracle.append(replace(ideal, jacobian=J.position[0], tilt=T))
        sagged.append(ideal)

    def z(rs):
        c = complete_json(decompose_session(rs, COMPLETE, gravity_tilt=True), rs)
        return list(c["identifiable"].values()) + c["combinations"]

    for v in z(oracle):
        lo, hi = v["z_rms_honest_range"]
        assert lo < v["z_rms_vs_truth"] < hi and lo < v["z_rms_vs_expectation"] < hi, v
    # calib's sagged Jacobian of the true geometry: the standard errors honest, and against
    # the truth at least twice as close as the nominal posture's Jacobian (measured on
    # seed 20261212's robot: 1.00-1.38 against 1.5-10.5)
    sag, nominal = z(sagged), z([replace(r, jacobian=r.structure) for r in sagged])
    for v in sag:
        lo, hi = v["z_rms_honest_range"]
        assert lo < v["z_rms_vs_expectation"] < hi and lo < v["z_rms_vs_truth"] < hi, v
    worst = [max(v["z_rms_vs_truth"] for v in e) for e in (sag, nominal)]
    print(f"rms |z| vs truth, worst: sagged {worst[0]:.2f}, nominal posture {worst[1]:.2f}")
    assert worst[0] < 0.5 * worst[1], worst
