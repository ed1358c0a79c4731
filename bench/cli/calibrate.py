"""``calbench calibrate`` and ``calbench identifiability``: identification of measured data."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

from bench.cli.common import EXIT_NOT_CONVERGED, EXIT_OK, progress
from bench.cli.outputs import Staged, check_outputs
from calib.errors import CalibInputError

__all__ = ["cmd_calibrate", "cmd_identifiability"]


def _selection(args, model):
    if args.case is not None:
        return f"case:{args.case}"
    return _clip_ranges(args.params, model) if args.params is not None else None


def _clip_ranges(spec: str, model) -> str:
    """``spec`` with every range ending at the model's largest parameter number.

    The same selection, answered at once: ``1-1000000000000`` is ``1-<last>``.
    A range that starts beyond the last number names no parameter (an error).
    """
    import re

    last = max(p.number for p in model.parameters)
    items = []
    for item in spec.split(","):
        m = re.fullmatch(r"\s*(\d+)\s*-\s*(\d+)\s*", item)
        if m and int(m.group(2)) > last:
            if int(m.group(1)) > last:
                raise CalibInputError(
                    f"--params: range {item.strip()!r} names no parameter of this model "
                    f"(the last number is {last})"
                )
            item = f"{m.group(1)}-{last}"
        items.append(item)
    return ",".join(items)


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


def _weights(items: list[tuple[str, float]], option: str) -> dict[str, float]:
    """``NAME=W`` items (parsed and bounded by :func:`bench.cli.options.weight_item`)."""
    return dict(items)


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
        if args.sigma_joints is not None or args.sigma_attitude is not None:
            raise CalibInputError("--sigma-joints/--sigma-attitude need --sigma-position")
        return None
    joints = None
    if args.sigma_joints is not None:
        vals = args.sigma_joints  # finite, each 0 or >= 1e-12 (bench.cli.options.sigma_list)
        if len(vals) != model.n_joints:
            raise CalibInputError(
                f"--sigma-joints: {model.n_joints} values expected (one per joint), got {len(vals)}"
            )
        f = [model.angle_factor if j == "R" else model.length_factor for j in model.joints]
        joints = [v * fj for v, fj in zip(vals, f, strict=True)]
        for j, (kind, v) in enumerate(zip(model.joints, joints, strict=True)):
            _noise_bound("--sigma-joints", v, kind == "R", model, f" (joint {j + 1})")
    _noise_bound("--sigma-position", args.sigma_position * model.length_factor, False, model)
    if args.sigma_attitude is not None:
        _noise_bound("--sigma-attitude", args.sigma_attitude * model.angle_factor, True, model)
    try:
        return NoiseModel(
            position=args.sigma_position * model.length_factor,
            attitude=(args.sigma_attitude or 0.0) * model.angle_factor,
            joints=joints,
        )
    except ValueError as e:
        raise CalibInputError(f"--sigma-*: {e}") from None


def _noise_bound(option: str, value: float, angle: bool, model, what: str = "") -> None:
    """A declared noise beyond the plausibility bound of a length or angle is refused.

    A noise of 100 m or two turns is no instrument; near 1e300 the whitened
    covariance overflows (calib.io.plausibility bounds, in the model's units).
    """
    from calib.io.plausibility import MAX_ANGLE, MAX_LENGTH

    bound, factor = (MAX_ANGLE, model.angle_factor) if angle else (MAX_LENGTH, model.length_factor)
    if value > bound:
        unit = model.angle_unit if angle else model.length_unit
        raise CalibInputError(
            f"{option}: implausible noise {value / factor:.6g} {unit}{what}; expected at most "
            f"{bound / factor:.6g} {unit}"
        )


def cmd_calibrate(args) -> int:
    from bench.cli.blas_start import started_on_one_thread
    from calib.static.threads import assume_limited, fit_threads

    # the whole command on the fits' BLAS threads (calib.static.threads): outside the fits
    # it has no BLAS work worth a second thread, and OpenBLAS's idle threads of the
    # default setting cost a quarter of a CPU-second at 10,000 postures; when OpenBLAS
    # started on one thread (bench.cli.blas_start) there is nothing to limit, and
    # threadpoolctl's import and survey of the libraries (10-20 ms) are not paid
    with assume_limited() if started_on_one_thread() else fit_threads():
        return _calibrate(args)


def _calibrate(args) -> int:
    from bench.cli.export_robot import check_exports, prepare_exports
    from calib.io import model_to_toml, read_measurements, read_model
    from calib.io.result_json import json_text
    from calib.static.base import select_base
    from calib.static.identify import identify
    from calib.static.report import convergence_table, estimates_table, statistics_text, xtx_table
    from calib.static.results import holdout_check, result_record

    _check_paths(args)
    model, data = _load(args)
    check_exports(model, args)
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
        from bench.labels import HELDOUT_READINGS

        print(
            f"\n{HELDOUT_READINGS} ({check.n_points} points from {args.holdout}): RMS "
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
    # every output is made in memory first and written last, together: a failure leaves none
    exports = prepare_exports(result.model, args)  # checked before anything is written
    if exports is not None:
        record["export"] = exports.record()
    staged = Staged()
    staged.add(args.out, json_text(record))
    if args.write_model:
        staged.add(args.write_model, model_to_toml(result.model))
    if exports is not None:
        for path, text in exports.texts.items():
            staged.add(path, text)
    if args.plots:
        _stage_plots(result, Path(args.plots), staged)
    staged.commit()
    for path in exports.texts if exports is not None else ():
        print(f"wrote {path}", file=sys.stderr)
    print(f"\nwrote {args.out}")
    return EXIT_OK if result.converged else EXIT_NOT_CONVERGED


PLOT_FILES = ("convergence.png", "residuals.png")


def _check_paths(args) -> None:
    """Output locations usable, and no output the same file as an input or another output."""
    check_outputs(
        {"MODEL": args.model, "DATA": args.data, "--holdout": args.holdout},
        {
            "--out": args.out,
            "--write-model": args.write_model,
            "--write-urdf": args.write_urdf,
            "--write-mjcf": args.write_mjcf,
        },
        {"--plots": (args.plots, PLOT_FILES)},
    )


def _stage_plots(result, folder: Path, staged: Staged) -> None:
    """Render the figures in a private temporary folder and keep their bytes for ``folder``."""
    import tempfile

    from bench.report.figures import plot_convergence, plot_residual_histograms

    with tempfile.TemporaryDirectory(prefix="calbench-plots-") as tmp:
        plot_convergence(result, Path(tmp) / PLOT_FILES[0])
        plot_residual_histograms(result, Path(tmp) / PLOT_FILES[1])
        for name in PLOT_FILES:
            staged.add_file(folder / name, Path(tmp) / name)


def cmd_identifiability(args) -> int:
    from calib.static.base import select_base
    from calib.static.registration import registration_verdicts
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
    print(
        "\n".join(
            ["  registration:", *(f"    {v}" for v in registration_verdicts(sel.report, model))]
        )
    )
    if sel.determined.warning():  # fewer determined than the structure allows
        print(f"calbench: warning: {sel.determined.warning()}", file=sys.stderr)
    if args.xtx:
        print("\nX^T X (lengths in the model unit, angles in rad):")
        row_scale = 1.0 if sel.whitened else model.length_factor
        print(format_xtx(sel.jacobian, model, sel.candidates, row_scale=row_scale))
    return EXIT_OK
