"""``calbench calibrate`` and ``calbench identifiability``: identification of measured data."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

from bench.cli.common import EXIT_NOT_CONVERGED, EXIT_OK, check_writable, progress
from calib.errors import CalibInputError

__all__ = ["cmd_calibrate", "cmd_identifiability"]


def _selection(args, model):
    if args.case is not None:
        return f"case:{args.case}"
    return args.params


def _load(args):
    from calib.io import read_measurements, read_model

    model = read_model(args.model)
    data = read_measurements(args.data, model)
    if args.as_pose:
        model, data = _as_pose(model, data)
    return model, data


def _as_pose(model, data):
    from calib.static.poses import points_to_poses

    try:
        return points_to_poses(model, data)
    except ValueError as e:
        raise CalibInputError(str(e)) from None


def _weights(items: list[str], option: str) -> dict[str, float]:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        try:
            out[key.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep or not key.strip():
            raise CalibInputError(f"{option} {item!r}: expected NAME=WEIGHT")
    return out


def _fit_kwargs(args, model) -> dict:
    """The fit options of ``calibrate`` and ``identifiability``, SI.

    ``--attitude-weight`` is per file unit ``[length_unit^2/rad^2]``: in SI it
    is ``W * length_factor ** 2`` [m^2/rad^2]; the ``--sigma-*`` options are
    in the model file's units.
    """
    return dict(
        site_weights=_weights(args.site_weight, "--site-weight"),
        posture_weights=_weights(args.posture_weight, "--posture-weight"),
        jacobian=args.jacobian,
        use_position=args.use in ("both", "position"),
        use_attitude=args.use in ("both", "attitude"),
        attitude_form=args.attitude_form,
        attitude_weight=args.attitude_weight * model.length_factor**2,
        rank_rtol=args.rank_rtol,
        noise=_noise(args, model),
    )


def _file_progress(args, header: str, model, whitened: bool):
    """Progress lines with the SSQ in the file's units, as Table 2.2 prints it."""
    show = progress(args.quiet, header)
    if show is None:
        return None
    scale = 1.0 if whitened else model.length_factor**2

    def callback(log):
        show(replace(log, ssq=log.ssq / scale))

    return callback


def _noise(args, model):
    """The declared noise of ``--sigma-*`` in SI, or None."""
    from calib.static.noise import NoiseModel

    if args.sigma_position is None:
        if args.sigma_joints or args.sigma_attitude:
            raise CalibInputError("--sigma-joints/--sigma-attitude need --sigma-position")
        return None
    joints = None
    if args.sigma_joints:
        try:
            vals = [float(v) for v in args.sigma_joints.split(",")]
        except ValueError:
            raise CalibInputError(
                f"--sigma-joints {args.sigma_joints!r}: expected numbers separated by commas"
            ) from None
        if len(vals) != model.n_joints:
            raise CalibInputError(
                f"--sigma-joints: {model.n_joints} values expected (one per joint), got {len(vals)}"
            )
        f = [model.angle_factor if j == "R" else model.length_factor for j in model.joints]
        joints = [v * fj for v, fj in zip(vals, f, strict=True)]
    try:
        return NoiseModel(
            position=args.sigma_position * model.length_factor,
            attitude=args.sigma_attitude * model.angle_factor,
            joints=joints,
        )
    except ValueError as e:
        raise CalibInputError(f"--sigma-*: {e}") from None


def cmd_calibrate(args) -> int:
    from calib.io import read_measurements, read_model, write_json, write_model
    from calib.static.base import select_base
    from calib.static.identify import identify
    from calib.static.report import convergence_table, estimates_table, statistics_text, xtx_table
    from calib.static.results import holdout_check, result_record

    check_writable(args.out, args.write_model)
    model, data = _load(args)
    holdout = read_measurements(args.holdout, model) if args.holdout else None
    if holdout is not None and args.as_pose:
        holdout = _as_pose(read_model(args.model), holdout)[1]
    if holdout is not None and not holdout.has_position.any():
        raise CalibInputError("held-out data contain no positions", path=args.holdout)
    header = f"calibrating {model.name}: {len(data)} calibration points from {args.data}"
    kw = _fit_kwargs(args, model)
    spec = _selection(args, model)
    # no --params/--case: the base set of `calbench identifiability` with the same options
    params = spec if spec else select_base(model, data, **kw)
    result = identify(
        model,
        data,
        params=params,
        loss=args.loss,
        max_iter=args.max_iter,
        keep_outliers=args.keep_outliers,
        callback=_file_progress(args, header, model, kw["noise"] is not None),
        **kw,
    )
    check = holdout_check(model, result.model, holdout) if holdout is not None else None
    for alert in result.alerts:  # excluded points, too few determined, residuals >> noise
        print(f"calbench: warning: {alert}", file=sys.stderr)
    if result.selection_note:
        print(result.selection_note)
        print()
    print(convergence_table(result))
    print()
    print(statistics_text(result))
    print()
    print(estimates_table(result))
    print()
    print(result.identifiability.text())
    if result.noise_check is not None:
        nc = result.noise_check
        print(
            f"\nresiduals against the declared noise: chi2 = {nc.chi2:.1f} on {nc.dof} "
            f"degrees of freedom, p = {nc.p_value:.3g}"
            + ("  (larger than the noise explains)" if nc.p_value < 1e-3 else "")
        )
    if args.xtx:
        print("\nX^T X at the solution (lengths in the model unit, angles in rad):")
        print(xtx_table(result))
    if check is not None:
        L = model.length_factor
        print(
            f"\nheld-out ({check.n_points} points from {args.holdout}): RMS position error "
            f"{check.rms_before / L:.6g} -> {check.rms_after / L:.6g} {model.length_unit}"
        )
    record = result_record(
        result,
        holdout=check,
        inputs={
            "model": str(args.model),
            "data": str(args.data),
            **({"holdout": str(args.holdout)} if args.holdout else {}),
        },
    )
    if args.plots:
        from bench.report.figures import plot_convergence, plot_residual_histograms

        Path(args.plots).mkdir(parents=True, exist_ok=True)
        plot_convergence(result, Path(args.plots) / "convergence.png")
        plot_residual_histograms(result, Path(args.plots) / "residuals.png")
    if args.write_model:
        write_model(result.model, args.write_model)
    write_json(record, args.out)
    print(f"\nwrote {args.out}")
    return EXIT_OK if result.converged else EXIT_NOT_CONVERGED


def cmd_identifiability(args) -> int:
    from calib.static.base import select_base
    from calib.static.report import format_xtx

    model, data = _load(args)
    spec = _selection(args, model)
    sel = select_base(model, data, params=spec or None, **_fit_kwargs(args, model))
    print(
        f"{model.name}: {sel.problem.n_postures} postures, {len(sel.problem.data)} calibration "
        f"points (at the model's initial values)"
    )
    print(sel.report.text())
    print("  a base set: " + " ".join(sel.names))
    if sel.determined.warning():  # fewer determined than the structure allows
        print(f"calbench: warning: {sel.determined.warning()}", file=sys.stderr)
    if args.xtx:
        print("\nX^T X (lengths in the model unit, angles in rad):")
        row_scale = 1.0 if sel.whitened else model.length_factor
        print(format_xtx(sel.jacobian, model, sel.candidates, row_scale=row_scale))
    return EXIT_OK
