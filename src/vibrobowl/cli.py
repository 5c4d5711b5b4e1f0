"""The ``vibrobowl`` command line.

Human-readable tables by default; ``--json`` prints exactly one JSON object on stdout and
nothing else. A bad input (config key, value, file) prints one message per problem on
stderr and exits with status 2, never with a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import math
import sys
from pathlib import Path

from . import __version__, config, design
from .errors import ConfigError, UserError


def _parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("config", metavar="CONFIG", help="scenario YAML file")
    common.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config key, e.g. --set machine.mass=14 (value parsed as YAML; repeatable)",
    )
    common.add_argument(
        "--json", action="store_true", help="print exactly one JSON object on stdout"
    )

    p = argparse.ArgumentParser(
        prog="vibrobowl",
        description=(
            "Vibratory finishing in a toroidal bowl: machine dynamics and a DEM of the media."
        ),
    )
    p.add_argument("--version", action="version", version=f"vibrobowl {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    m = sub.add_parser(
        "motion",
        parents=[common],
        help="steady motion and run-up of the bowl",
        description="Solve the 6-DOF + drive model (seed paper eqs. 2–9) and "
        "report the bowl's steady motion per separation angle.",
    )
    m.add_argument(
        "--gamma",
        type=float,
        nargs="+",
        metavar="DEG",
        help="separation angles γ in deg, [0, 360) (default: the config's)",
    )
    m.add_argument(
        "--out",
        type=Path,
        metavar="FILE.h5",
        help="write the steady state and the run-up per γ to HDF5",
    )
    m.add_argument(
        "--plots",
        type=Path,
        metavar="DIR",
        help="write the paper's Figs. 4–6, a resonance curve and Table 3 here",
    )
    m.set_defaults(run=_motion)

    d = sub.add_parser(
        "design",
        parents=[common],
        help="design calculation, eqs. 10–20",
        description="Unbalance drive, motor power, spring stiffness, damping "
        "and natural frequencies (seed paper eqs. 10–20), empty and with the charge on "
        "board; the drive shaft's stresses against the paper's Table 4.",
    )
    d.add_argument(
        "--charge-mass",
        metavar="KG",
        help="mass of the media and parts riding with the bowl, kg (default: the config's "
        "design.charge_mass); the loaded figures take it as a rigid ring at the channel's "
        "mean radius",
    )
    d.set_defaults(run=_design)

    r = sub.add_parser(
        "run",
        parents=[common],
        help="DEM run: fill, settle, vibrate, measure",
        description="Fill the bowl with the media, settle them, vibrate the "
        "bowl with its motion and measure circulation and wall "
        "energy; results to HDF5.",
    )
    r.add_argument(
        "--out",
        type=Path,
        metavar="FILE.h5",
        help="results file (default: the config's output.path)",
    )
    r.add_argument(
        "--resume",
        action="store_true",
        help="continue an interrupted run from FILE.checkpoint.npz (written every "
        "output.checkpoint_interval wall seconds)",
    )
    r.set_defaults(run=_run)

    pp = sub.add_parser(
        "parts",
        parents=[common],
        help="the parts' sphere clumps and masses",
        description="Build each parts[] group's mesh, its mass properties "
        "and its sphere fill; report the fill's surface deviation "
        "and volume ratio (tune parts[].fill with them).",
    )
    pp.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="write parts.png (each part's mesh outline and its spheres) here",
    )
    pp.set_defaults(run=_parts)

    sw = sub.add_parser(
        "sweep",
        help="many runs from a sweep file, parallel and resumable",
        description="Run every case of a sweep file (a base config, common "
        "overrides, axes of values, repeats over seeds) as "
        "`vibrobowl run` does, on a local process pool or a Dask "
        "cluster; results per case and DIR/summary.csv.",
    )
    sw.add_argument("sweep", metavar="SWEEP.yaml", type=Path, help="the sweep file")
    sw.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="output folder (default: the sweep file's name without .yaml)",
    )
    sw.add_argument(
        "--workers",
        type=int,
        metavar="N",
        default=1,
        help="cases at once (local pool; each gets cores // N threads); with "
        "--dask local, the LocalCluster's workers (default 1)",
    )
    sw.add_argument(
        "--dask",
        metavar="ADDRESS|local",
        help="run on the Dask scheduler at ADDRESS, or on a LocalCluster",
    )
    sw.add_argument(
        "--resume", action="store_true", help="run only the cases without a summary.json"
    )
    sw.add_argument("--json", action="store_true", help="print exactly one JSON object on stdout")
    sw.set_defaults(run=_sweep, needs_config=False)

    rep = sub.add_parser(
        "report",
        help="figures of a run's results file or a sweep folder",
        description="PNGs of a `vibrobowl run` results file (circulation "
        "against time, the unrolled torus energy map, the parts' "
        "maps, the media seen from above and in the "
        "cross-section; with a finishing section in the run's "
        "config, each part's Ra against finishing time) or of a `vibrobowl sweep` folder "
        "(circulation and uniformity against the first axis, "
        "throughput).",
    )
    rep.add_argument(
        "results",
        metavar="FILE.h5|DIR",
        type=Path,
        help="written by vibrobowl run, or a vibrobowl sweep folder",
    )
    rep.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        default=Path("report"),
        help="folder for the PNGs (default: report)",
    )
    rep.add_argument("--json", action="store_true", help="print exactly one JSON object on stdout")
    rep.set_defaults(run=_report, needs_config=False)
    return p


# Python's youngest generation is collected every this many allocations in the command's
# process: at the default, 700, a warm start spent a visible share of its time in
# collections that walked the objects of the imports and of Taichi's front end, which
# outlive them (benchmarks/HISTORY.md, issue 23's twenty-seventh part). The stepping that
# follows allocates little.
YOUNG_COLLECTED_EVERY = 50_000


def entry() -> None:
    """The ``vibrobowl`` command: :func:`main` as :func:`run_and_exit` runs it."""
    run_and_exit(main)


def run_and_exit(run) -> None:
    """A process's work ``run()`` (which returns the exit status) with Python's garbage
    collection made less frequent (:data:`YOUNG_COLLECTED_EVERY`), then a quick end of the
    process (:func:`end_quickly`): the command's, and a sweep's case worker's."""
    gc.set_threshold(YOUNG_COLLECTED_EVERY, *gc.get_threshold()[1:])
    code = run()
    end_quickly()
    raise SystemExit(code)


def end_quickly() -> None:
    """Ready the process to end without Python's last walk over its objects: Taichi ended
    (its cache on disk written, its memory freed: vibrobowl.kernels.runtime.shut_down) and
    every object left frozen out of the garbage collector. Python's finalisation otherwise
    runs a full collection over all of Taichi's, trimesh's and SciPy's objects: 0.3–0.5 s
    of every run's end on 2 cores, for nothing — the results and locks are closed by then,
    and what must run at the end is an ``atexit`` handler (the spinners' shutdown,
    ``weakref.finalize``), which still runs."""
    sys.stdout.flush()
    sys.stderr.flush()
    runtime = sys.modules.get("vibrobowl.kernels.runtime")  # (not imported: never started)
    if runtime is not None:
        runtime.shut_down()
    gc.freeze()


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        scenario = (
            config.load(args.config, args.overrides)
            if getattr(args, "needs_config", True)
            else None
        )
        result = args.run(args, scenario)
    except UserError as exc:
        label = getattr(exc, "label", "error: ")  # ("" for an interrupted run)
        print(f"vibrobowl {args.command}: {label}{exc}", file=sys.stderr)
        return exc.exit_code
    except _StopNow as exc:
        print(f"vibrobowl {args.command}: stopped at once, nothing saved", file=sys.stderr)
        return 128 + exc.signum
    except OSError as exc:  # a path the system refuses (a name too long, say) where no
        # check above named it: the system's words and the path, not a traceback
        print(f"vibrobowl {args.command}: error: {_os_problem(exc)}", file=sys.stderr)
        return UserError.exit_code
    code = result.pop("_exit", 0) if isinstance(result, dict) else 0
    if args.json:
        print(json.dumps(result, allow_nan=False))
    return code


def _os_problem(exc: OSError) -> str:
    """An OSError in words: what the system said, and of which path (cut short)."""
    words = exc.strerror or str(exc)
    if exc.filename is None:
        return words
    name = str(exc.filename)
    if len(name) > 120:
        return f"'{name[:60]}…{name[-40:]}' ({len(name):,} characters): {words}"
    return f"'{name}': {words}"


# ---------------------------------------------------------------------------------------
def _motion(args, scenario) -> dict:
    from .dynamics.study import run_study, summary

    gammas = args.gamma or [scenario.machine.unbalance.separation_deg]
    _check_gammas(gammas, named=args.out is not None)
    _check_motion_outputs(args)
    wants_startup = args.out is not None or args.plots is not None
    if wants_startup:
        _announce_run_ups(scenario, len(gammas))
    results = run_study(scenario, gammas, with_startup=wants_startup)
    out = summary(scenario, results)
    new = args.out is not None and not args.out.exists()
    if args.out is not None:
        from .results import write_motion  # (h5py: imported for the results file only)

        write_motion(args.out, scenario, results, out["natural_frequencies_hz"])
    written = []
    if args.plots is not None:
        from .report.common import write_all  # (matplotlib: imported for figures only)

        try:
            written = write_all(
                args.plots, lambda folder: _motion_plots(folder, scenario, results), "--plots"
            )
        except BaseException:
            if new:  # (the results and their figures, or neither)
                args.out.unlink(missing_ok=True)
            raise
    if not args.json:
        _print_motion(out)
        for path in ([args.out] if args.out else []) + written:
            print(f"wrote {path}")
    return out


def _check_out_file(out: Path, config) -> None:
    """Refuse a results file ``--out`` that is a folder, under a file, or the config file it
    is run from."""
    from .results.files import not_a_folder

    if out.is_dir():
        raise UserError(f"--out '{out}' is a directory; give a file name (FILE.h5)")
    if problem := not_a_folder(out.parent):
        raise UserError(f"cannot write '{out}': {problem}")
    if out.resolve() == Path(config).resolve():
        raise UserError(f"--out '{out}' is the config file itself; give another file name")


def _check_gammas(gammas: list[float], named: bool) -> None:
    """Refuse an angle outside [0, 360), and, for a results file (``named``), two that name
    one group of it (to the 6 digits of :func:`vibrobowl.results.gamma_label`)."""
    for g in gammas:
        if not (math.isfinite(g) and 0.0 <= g < 360.0):
            raise ConfigError(f"--gamma {g:g}: a separation angle must be in [0, 360) deg")
    if not named:
        return
    from .results import gamma_label  # (h5py: imported for the results file only)

    groups: dict = {}
    for k, g in enumerate(gammas):
        first = groups.setdefault(gamma_label(g), k)
        if first != k:
            raise ConfigError(
                f"--gamma {gammas[first]!r} and {g!r} are the same angle to the 6 digits that "
                f"name its results ({gamma_label(g)}): give each angle once"
            )


# a run-up solve estimated longer than this (s) is announced before it starts
MOTION_SAYS_AFTER = 10.0


def _announce_run_ups(scenario, count: int) -> None:
    """Say on stderr how long the ``count`` run-ups will take to solve, if long."""
    from . import budget

    solve = count * scenario.motion.startup_time * budget.ODE_SECONDS_PER_SECOND
    if solve > MOTION_SAYS_AFTER:
        print(
            f"vibrobowl motion: solving {count} run-up(s) of {scenario.motion.startup_time:g} s "
            f"(motion.startup_time): roughly {budget.duration_words(solve)}",
            file=sys.stderr,
            flush=True,
        )


def _check_motion_outputs(args) -> None:
    """Refuse, before the study, a ``--out`` that is a folder or the config file, a
    ``--plots`` that is a file or has a figure's name taken by a folder, and a ``--out``
    that is the ``--plots`` folder or one of its figures."""
    out, plots = args.out, args.plots
    if out is not None:
        _check_out_file(out, args.config)
    if plots is None:
        return
    from .report.dynamics import FIGURES  # (matplotlib: imported for figures only)

    if plots.exists() and not plots.is_dir():
        raise UserError(f"--plots '{plots}' is a file; give a directory")
    taken = next((plots / name for name in FIGURES if (plots / name).is_dir()), None)
    if taken is not None:  # (report.common.write_all would refuse it after the study)
        raise UserError(f"--plots '{plots}': '{taken}' is a folder; remove it, or give another")
    if out is not None and out.resolve() == plots.resolve():
        raise UserError(f"--out '{out}' is the --plots folder too; give each its own name")
    if out is not None and out.resolve() in {(plots / name).resolve() for name in FIGURES}:
        raise UserError(
            f"--out '{out}' is one of the figures --plots writes ({', '.join(FIGURES)}); "
            "give another file name"
        )


def _motion_plots(folder: Path, scenario, results) -> list[Path]:
    from .dynamics.model import MachineModel
    from .report import dynamics as figs

    bowl = scenario.bowl
    own = scenario.machine.unbalance.separation_deg
    first = next((r for r in results if r.gamma_deg == own), results[0])
    model = MachineModel.from_config(scenario.machine, first.gamma_deg)
    return [
        figs.fig4_displacements(first, folder),
        figs.fig5_drive(first, model, design.natural_frequencies(scenario.machine), folder),
        figs.fig6_trajectories(results, bowl.mean_radius, bowl.center_height, folder),
        figs.fig_frequency_response(
            model, bowl.mean_radius, bowl.center_height, folder, first.gamma_deg
        ),
        *figs.table3(results, folder),
    ]


def _print_motion(out: dict) -> None:
    print("Steady motion (half peak-to-peak amplitudes)")
    head = (
        f"{'γ deg':>6} {'Ω rad/s':>9} | {'A_x1':>6} {'A_y1':>6} {'A_z1':>6} mm | "
        f"{'x_cm':>6} {'y_cm':>6} {'z_cm':>6} mm | {'φ':>7} {'θ':>7} {'ψ':>7} mrad"
    )
    print(head)
    print("-" * len(head))
    for i, g in enumerate(out["gamma_deg"]):
        a, c, t = out["amplitude_mm"][i], out["cm_amplitude_mm"][i], out["tilt_amplitude_rad"][i]
        print(
            f"{g:6g} {out['shaft_speed_rad_s'][i]:9.3f} | "
            + " ".join(f"{v:6.3f}" for v in a)
            + " mm | "
            + " ".join(f"{v:6.3f}" for v in c)
            + " mm | "
            + " ".join(f"{v * 1e3:7.3f}" for v in t)
            + " mrad"
        )
    nf = out["natural_frequencies_hz"]
    print("Natural frequencies (Hz): " + ", ".join(f"{k} {v:.3f}" for k, v in nf.items()))


# ---------------------------------------------------------------------------------------
def _run(args, scenario) -> dict:
    from . import budget, simulate
    from .results import write_run, write_run_xdmf, xdmf_path

    out = args.out if args.out is not None else Path(scenario.output.path)
    _check_out_file(out, args.config)
    # the XDMF is written beside the results as FILE.xdmf: it must be another file
    if xdmf_path(out).resolve() == out.resolve():
        raise UserError(
            f"--out '{out}' ends in .xdmf, the name of the XDMF file written beside the "
            "results (FILE.h5 → FILE.xdmf): give a file name such as FILE.h5"
        )
    if xdmf_path(out).is_dir():
        raise UserError(
            f"--out '{out}': its XDMF file '{xdmf_path(out)}' would be a directory that is "
            "there; give another file name"
        )

    def sized(size):  # (the run checks its size itself, an absurd one refused with figures)
        if size.wall_time > budget.LONG:
            # (from the scenario alone: the parts, not built yet, counted at their
            # fill.max_spheres and without their maps; checked again once built)
            parts = (
                f" (the parts counted at {size.members:,} spheres at most, their maps not yet)"
                if size.members
                else ""
            )
            print(
                f"vibrobowl run: at least {size.steps:,} steps of "
                f"{size.grains + size.members:,} particles, about "
                f"{budget.size_words(size.bytes)} of memory{parts}: roughly "
                f"{budget.duration_words(size.wall_time)} at {budget.RATE / 1e6:g} M "
                f"particle-steps/s (more cores run faster)",
                file=sys.stderr,
                flush=True,
            )

    from tqdm import tqdm

    bars: dict = {}

    def progress(stage, done, total, rate):
        bar = bars.get(stage)
        if bar is None:
            for other in bars.values():
                other.close()
            bar = bars[stage] = tqdm(
                total=total,
                desc=stage,
                file=sys.stderr,
                dynamic_ncols=True,
                mininterval=0.5,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.3f}/{total:.3f} s simulated "
                "[{elapsed}<{remaining}{postfix}]",
            )
        if rate:
            bar.set_postfix_str(f"{rate / 1e6:.2f} M particle-steps/s", refresh=False)
        bar.update(min(done, total) - bar.n)

    from . import lock
    from .checkpoint import Interrupted, path_for, stop_requested

    saved = path_for(out)
    # one run at a time writes this output; SIGINT and SIGTERM save a checkpoint and stop
    with lock.holding(lock.for_results(out), str(out)), _stopping_on_signals("run"):
        try:
            result = simulate.run(
                scenario,
                base=Path(args.config).resolve().parent,
                progress=progress,
                checkpoint=saved,
                resume=args.resume,
                sized=sized,
            )
        except Interrupted as exc:
            if exc.path is not None:
                exc.args = (f"{exc}; resume with: {_resume_command(args, out)}",)
            raise
        finally:
            for bar in bars.values():
                bar.close()
        result.summary = result.summary.with_output(out)
        write_run(out, scenario, result)
        try:
            xdmf = write_run_xdmf(out)
        except BaseException:  # (no results without their XDMF: never half of an output)
            out.unlink(missing_ok=True)
            raise
        saved.unlink(missing_ok=True)  # the result is whole: nothing left to resume
        late = stop_requested()
        if late:  # (the signal came in the last chunk of steps: the run had nothing left)
            import signal

            print(
                f"vibrobowl run: {signal.Signals(late).name} came as the run ended: its "
                f"results are whole ({out}), there is nothing to resume",
                file=sys.stderr,
                flush=True,
            )
    s = result.summary.to_dict()
    if not args.json:
        print(
            f"media {s['media_count']} grains, {s['lost_particles']} lost; "
            f"{s['steps']} steps of {s['time_step_s']:.3g} s "
            f"({s['particle_steps_per_s'] / 1e6:.2f} M particle-steps/s vibrating)"
        )
        print(
            f"circulation {s['circulation_rate_rad_s']:+.4f} rad/s "
            f"({s['circulation_speed_mm_s']:+.2f} mm/s at R_t; + = counter-clockwise "
            f"from above), poloidal {s['poloidal_rate_rad_s']:+.3f} rad/s"
        )
        line = f"wall energy {s['wall_energy_J']:.4g} J over the window"
        if s["wall_energy_cov"] is not None:
            line += f", CoV {s['wall_energy_cov']:.3f}"
        if s["energy_balance_error"] is not None:
            line += f"; energy balance error {s['energy_balance_error']:.2%}"
        print(line)
        print(f"wrote {out} and {xdmf}")
    return s


def _resume_command(args, out: Path) -> str:
    """The command line that resumes this run."""
    import shlex

    words = ["vibrobowl", "run", args.config]
    for item in args.overrides:
        words += ["--set", item]
    words += ["--out", str(out)] + (["--json"] if args.json else []) + ["--resume"]
    return shlex.join(words)


class _StopNow(BaseException):
    """A second SIGINT or SIGTERM: stop at once, without a checkpoint."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


@contextlib.contextmanager
def _stopping_on_signals(command: str, forward=None):
    """SIGINT and SIGTERM ask the run to save its checkpoint and stop at the end of the
    current chunk of steps (:func:`vibrobowl.checkpoint.request_stop`; ``forward(signum)``
    passes it on, to a sweep's cases); a second one stops it at once. The handlers before
    are restored after."""
    import signal

    from . import checkpoint

    def handler(signum, _frame):
        if checkpoint.stop_requested():
            raise _StopNow(signum)
        checkpoint.request_stop(signum)
        if forward is not None:
            forward(signum)
        print(
            f"\nvibrobowl {command}: {signal.Signals(signum).name}: saving a checkpoint at the "
            f"end of this chunk of steps, then stopping (once more: stop at once, unsaved)",
            file=sys.stderr,
            flush=True,
        )

    checkpoint.clear_stop()
    previous = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, handler)
    except ValueError:  # not the main thread: signals stay as they are
        pass
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
        checkpoint.clear_stop()


def _parts(args, scenario) -> dict:
    import numpy as np

    from .dem.setup import part_templates
    from .results.files import not_a_folder

    if args.out is not None and (problem := not_a_folder(args.out)):  # (before the fills)
        raise UserError(f"--out '{args.out}': {problem}; give a directory")
    base = Path(args.config).resolve().parent
    templates = part_templates(scenario, base)
    out = {
        "parts": [
            {
                "group": k,
                "name": t.name,
                "count": scenario.parts[k].count,
                "material": scenario.parts[k].material,
                "spheres": len(t.radii),
                "deviation_mm": 1e3 * t.deviation,
                "volume_ratio": t.volume_ratio,
                "mass_g": 1e3 * t.mass,
                "inertia_kg_m2": [float(v) for v in t.inertia],
                "length_mm": float(1e3 * np.ptp(t.mesh.vertices[:, 0])),
                "sphere_radius_mm": [float(1e3 * t.radii.min()), float(1e3 * t.radii.max())],
                "faces": len(t.mesh.faces),
            }
            for k, t in enumerate(templates)
        ]
    }
    if args.out is not None:
        from .report.common import write_all
        from .report.parts import fill_views

        made = write_all(args.out, lambda folder: [fill_views(templates, folder)])
        out["figures"] = [str(p) for p in made]
    if not args.json:
        if not templates:
            print("no parts in this config")
        for p in out["parts"]:
            print(
                f"parts.{p['group']}: {p['name']} ×{p['count']} ({p['material']}), "
                f"{p['length_mm']:.1f} mm long, {p['mass_g']:.2f} g; {p['spheres']} spheres "
                f"of {p['sphere_radius_mm'][0]:.2f}–{p['sphere_radius_mm'][1]:.2f} mm, "
                f"surface deviation {p['deviation_mm']:.3f} mm, volume ratio "
                f"{p['volume_ratio']:.3f}"
            )
        for path in out.get("figures", []):
            print(f"wrote {path}")
    return out


def _sweep(args, _scenario) -> dict:
    from . import sweep as sweeps

    if args.workers < 1:
        raise UserError(f"--workers {args.workers}: give at least 1")
    spec = sweeps.load(args.sweep)
    out = args.out if args.out is not None else Path(args.sweep.stem)

    def progress(done, total, rec):
        s = rec["summary"]
        if s:
            what = f"{s['circulation_rate_rad_s']:+.3f} rad/s, {s['wall_time_s']:.0f} s"
        elif rec["status"] == "pending":
            what = "stopped (its checkpoint kept)"
        else:
            what = f"failed: {rec['error']}"
        print(f"case {done}/{total} {rec['id']}: {what}", file=sys.stderr, flush=True)

    from . import checkpoint

    # SIGINT and SIGTERM go on to the running cases (each saves its checkpoint); no new one
    with _stopping_on_signals("sweep", forward=sweeps.forward_signal):
        rows = sweeps.run(
            spec, out, workers=args.workers, dask=args.dask, resume=args.resume, progress=progress
        )
        stopped = checkpoint.stop_requested()
    counts = {k: sum(r["status"] == k for r in rows) for k in ("done", "failed", "pending")}
    if stopped:
        import shlex
        import signal

        words = ["vibrobowl", "sweep", str(args.sweep), "--out", str(out)]
        words += ["--workers", str(args.workers)] if args.workers != 1 else []
        words += ["--dask", args.dask] if args.dask else []
        exc = checkpoint.Interrupted(stopped, None, "")
        exc.args = (
            f"interrupted by {signal.Signals(stopped).name}; {counts['done']} of {len(rows)} "
            f"cases done, the others kept as far as they got; resume with: "
            + shlex.join(words + ["--resume"]),
        )
        raise exc
    result = {
        "cases": len(rows),
        **counts,
        "summary_csv": str(out / "summary.csv"),
        "out": str(out),
        "_exit": 1 if counts["failed"] else 0,
    }
    if not args.json:
        print(
            f"{counts['done']} of {len(rows)} cases done, {counts['failed']} failed; "
            f"wrote {out / 'summary.csv'}"
        )
    return result


def _report(args, _scenario) -> dict:
    from .report.run import report

    written = report(args.results, args.out)
    if not args.json:
        for path in written:
            print(f"wrote {path}")
    return {"figures": [str(p) for p in written]}


# ---------------------------------------------------------------------------------------
def _charge_mass(text: str) -> float:
    """The value of --charge-mass, kg: a finite number ≥ 0, or a ConfigError naming it."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0.0):
        raise ConfigError(f"--charge-mass {text!r}: give the charge's mass in kg, a number ≥ 0")
    return value


def _not_finite(value, name: str = "") -> str:
    """The first entry of a nested dict or list of results that is a number but not finite,
    as 'name = value' ('' if none)."""
    if isinstance(value, dict):
        items = [(f"{name}.{k}" if name else str(k), v) for k, v in value.items()]
    elif isinstance(value, (list, tuple)):
        items = [(f"{name}[{k}]", v) for k, v in enumerate(value)]
    else:
        number = isinstance(value, (int, float)) and not isinstance(value, bool)
        return f"{name} = {value}" if number and not math.isfinite(value) else ""
    for key, item in items:
        found = _not_finite(item, key)
        if found:
            return found
    return ""


def _design(args, scenario) -> dict:
    if args.charge_mass is not None:
        d = scenario.design.model_copy(update={"charge_mass": _charge_mass(args.charge_mass)})
        scenario = scenario.model_copy(update={"design": d})
    try:
        out = design.design_report(scenario)
    except ArithmeticError as exc:  # (an overflow, a zero divisor)
        raise ConfigError(
            f"the design calculation fails for this config ({type(exc).__name__}: {exc}): "
            "a machine, bowl or design value is far out of any machine's range"
        ) from None
    bad = _not_finite(out)
    if bad:
        raise ConfigError(
            f"the design calculation gives {bad} for this config: a machine, bowl or design "
            "value is far out of any machine's range"
        )
    if not args.json:
        ub, tg = out["unbalance"], out["targets"]
        print(
            f"Design targets: X = {tg['linear_amplitude_mm']:g} mm, "
            f"Φ = {tg['angular_amplitude_rad']:g} rad at ω = {tg['speed_rad_s']:g} rad/s"
        )
        print(f"  required force F0 (10)          {ub['required_force_N']:10.2f} N")
        print(f"  required moment M0 (10)         {ub['required_moment_Nm']:10.3f} N·m")
        print(f"  force per unbalance F_in (11)   {ub['force_per_unbalance_N']:10.2f} N")
        print(f"  separation angle γ (12)         {ub['separation_deg']:10.2f} deg")
        print(f"  static moment m_d·r_d (13)      {ub['static_moment_kg_m'] * 1e3:10.3f} g·m")
        print(
            f"  motor power P (14), η = {out['efficiency']:g}     {out['required_power_W']:10.1f} W"
        )
        units = {
            "x": "N/m",
            "y": "N/m",
            "z": "N/m",
            "phi": "N·m/rad",
            "theta": "N·m/rad",
            "psi": "N·m/rad",
        }
        print(
            f"{'':8}{'stiffness (Table-2 reading)':>28}{'as printed (15–18)':>20}"
            f"{'damping ξ=' + format(tg['damping_ratio'], 'g') + ' (19–20)':>24}"
            f"{'f0, Hz':>9}"
        )
        for c in design.COORDS:
            print(
                f"  {c:<6}{out['spring_stiffness'][c]:>20.1f} {units[c]:<7}"
                f"{out['spring_stiffness_printed'][c]:>20.1f}"
                f"{out['damping'][c]:>24.2f}{out['natural_frequencies_hz'][c]:>9.3f}"
            )
        _print_loaded(out["loaded"], units)
        _print_shaft(out["shaft"])
    return out


def _print_loaded(ld: dict, units: dict) -> None:
    ch = ld["charge"]
    if ch["mass_kg"] == 0:
        print("Under load: no charge (design.charge_mass = 0; give --charge-mass KG)")
        return
    i, a = ld["inertia_kg_m2"], ch["added_inertia_kg_m2"]
    print(
        f"Under load: charge M_c = {ch['mass_kg']:g} kg as a rigid ring at R_t = "
        f"{ch['radius_m']:g} m, h = {ch['height_m']:g} m (J_ψ += M_c·R_t², "
        f"J_φ = J_θ += M_c·(R_t²/2 + h²))"
    )
    print(
        f"  mass {ld['mass_kg']:.3f} kg; J_φ = J_θ = {i['phi']:.5f} (+{a['phi']:.5f}), "
        f"J_ψ = {i['psi']:.5f} (+{a['psi']:.5f}) kg·m²"
    )
    ub = ld["unbalance"]
    print(
        f"  F_in (11) {ub['force_per_unbalance_N']:.2f} N, γ (12) {ub['separation_deg']:.2f} deg, "
        f"m_d·r_d (13) {ub['static_moment_kg_m'] * 1e3:.3f} g·m, "
        f"motor power P (14) {ld['required_power_W']:.1f} W"
    )
    print(
        f"{'':8}{'stiffness (model)':>20}{'eqs. 15–18 loaded':>20}"
        f"{'ξ of the dampers':>18}{'f0, Hz':>9}"
    )
    for c in design.COORDS:
        print(
            f"  {c:<6}{ld['stiffness'][c]:>12.1f} {units[c]:<7}{ld['spring_stiffness'][c]:>20.1f}"
            f"{ld['damping_ratio'][c]:>18.3f}{ld['natural_frequencies_hz'][c]:>9.3f}"
        )
    print(f"  the springs go solid above a charge of {ld['max_charge_mass_kg']:.1f} kg")


def _print_shaft(sh: dict) -> None:
    print(
        f"Drive shaft (beam on two bearings): Ø{sh['diameter_mm']:g} mm, bearings at "
        + " and ".join(f"{b:g}" for b in sh["bearings_mm"])
        + " mm, unbalance planes at "
        + " and ".join(f"{p:g}" for p in sh["planes_mm"])
        + f" mm, coupling at {sh['coupling_mm']:g} mm; yield {sh['yield_strength_MPa']:g} MPa"
    )
    first = sh["checks"][0]
    print(
        f"  at Ω = {first['speed_rad_s']:g} rad/s: {first['load_per_unbalance_N']:.1f} N per "
        f"unbalance, torque {first['torque_Nm']:.3g} N·m (rated P/ω)"
    )
    print(
        f"  {'γ deg':>6}{'σ_vm MPa':>10}{'safety':>8}{'at mm':>7}{'bearings N':>16}"
        f"{'Table 4':>10}{'safety':>8}"
    )
    for c in sh["checks"]:
        paper = (
            f"{c['paper_von_mises_MPa']:>10g}{c['paper_safety_factor']:>8g}"
            if c["paper_von_mises_MPa"] is not None
            else f"{'—':>10}{'—':>8}"
        )
        bearings = "/".join(f"{r:.0f}" for r in c["bearing_reactions_N"])
        print(
            f"  {c['gamma_deg']:>6g}{c['von_mises_MPa']:>10.2f}{c['safety_factor']:>8.2f}"
            f"{c['peak_at_mm']:>7.0f}{bearings:>16}" + paper
        )
