"""``t6d bench``: how pose accuracy turns into grasp success, per object.

Runs the task env over estimators x objects x seeds, streams one record per attempt to
``<out>/records.jsonl`` (a rerun resumes), and writes ``summary.json``, ``report.md`` and the
plots. On its defaults (the main job): every available object, the oracle and three noise
levels, 2 seeds. The gripper is Menagerie's 2F-85 when found, else the built-in parallel jaw
(``--gripper-source``); the records, the summary and the report name it. The Panda needs Menagerie.

Estimators from outside (issue #12): a plug-in (``--estimator package.module:factory`` or a
registered name, ``--estimator-arg key=value``, ``--list-estimators``); ``t6d bench export
--out D`` writes the grid's episodes as a BOP split (``benchmark.export``) and
``--estimator bop:results.csv`` replays an estimator's BOP19 results for them
(``t6d.estimators.bop_replay``) -- open loop, one frame per episode; closed loop needs a live estimator, a
plug-in or ``remote:tcp://HOST:PORT`` served by ``t6d serve`` (``t6d.estimators.remote``).
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from benchmark.grid import BENCH_SEED_LIMIT
from benchmark.scenarios.registry import add_options
from cli.args import (finite_float, gripper_choice, gripper_source, int_range, positive_int, rgb_noise_choice,
                      robot_choice, writable_folder)
from envs.robots.gripper import GRIPPER_CHOICES, GRIPPER_MODELS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("action", nargs="?", choices=["run", "export", "leaderboard", "tasks", "show"], default="run",
                        help="run the benchmark (default), or export its episodes (objects x seeds, with the same "
                             "--robot and --depth-noise) as a BOP split into --out (benchmark.export: scene_id = "
                             "obj_id, im_id = seed) for an estimator elsewhere, whose results CSV replays with "
                             "--estimator bop:CSV -- open loop, one frame per episode (closed loop needs a plug-in "
                             "or t6d serve); or 'leaderboard DIR [DIR ...]': rank every estimator of finished "
                             "folders on their shared episodes (cli.leaderboard); or 'tasks DIR [DIR ...]': "
                             "success across the tasks of finished folders on the same episodes (cli.tasks); or "
                             "'show DIR KEY': the Rerun recording of one episode of a run, re-run from its key when "
                             "it was not recorded, its record checked against the stored one (cli.recordings)")
    from cli.leaderboard import add_arguments as add_leaderboard_arguments

    add_leaderboard_arguments(parser)  # its DIRs
    parser.add_argument("--out", default=None,
                        help="output folder (default runs/bench; a rerun resumes it); leaderboard / tasks: default "
                             "DIR/leaderboard / DIR/tasks of the first DIR")
    add_options(parser)  # --scene, --task, --loop and each type's own options (benchmark.scenarios)
    from cli.recordings import add_arguments as add_recording_arguments

    add_recording_arguments(parser)  # --record, --record-dir
    parser.add_argument("--latency", choices=["measured"], default="measured",
                        help="closed loop or moving target: an estimate of a frame taken at sim time t is applied "
                             "at t + latency; measured (default): each estimator's median wall time over a few "
                             "calls at the start of the run, kept in summary.json for resumes (benchmark.latency)")
    parser.add_argument("--latency-ms", type=finite_float(0.0), default=None, metavar="L",
                        help="a fixed latency of L ms for every estimator instead of the measured one")
    parser.add_argument("--objects", default="all", help="comma-separated BOP ids or names, or 'all'")
    parser.add_argument("--seeds", type=positive_int, default=None,
                        help="seeds 0 .. N-1 per (estimator, object) (default 2; with --study tolerance the preset's "
                             "17: a 95 %% Wilson interval +-15 points wide at 90 %% success)")
    parser.add_argument("--study", choices=["tolerance"],
                        help="tolerance: the preset study (benchmark.tolerance_study) -- every object (--objects), the "
                             "oracle and each structured noise family (ray, lateral, rot_x, rot_y, rot_z, rot_close, "
                             "rot_approach) at five levels on every seed, for each object the oracle lifts at least "
                             "once; --estimator, when given, adds estimators on the same episodes. The report "
                             "adds per-object tolerances, logistic fits and the rank correlation of pose metrics "
                             "with grasp success")
    parser.add_argument("--seed-offset", type=int_range(0, BENCH_SEED_LIMIT), default=0,
                        help=f"first seed (seeds lie in [0, {BENCH_SEED_LIMIT}))")
    parser.add_argument("--estimator", default=None,
                        help="comma-separated (default oracle,noisy): oracle, noisy (the --noise sweep), t6d (--checkpoint, else the shipped "
                             "one when it knows the objects), a plug-in 'package.module:factory' or registered name "
                             "(--list-estimators), 'bop:results.csv' (replay a BOP19 results CSV of 't6d bench "
                             "export'), 'remote:tcp://HOST:PORT' ('t6d serve'); any of them + '+depth' (refined on "
                             "the depth image, t6d.estimators.refine_depth) or '+depth_box' (the refiner from the box alone)")
    parser.add_argument("--estimator-arg", action="append", default=[], metavar="KEY=VALUE",
                        help="keyword argument of the plug-in factories (repeatable; Python literals, else strings)")
    parser.add_argument("--list-estimators", action="store_true",
                        help="print the built-in and the registered (entry point t6d_grasp.estimators) names, exit")
    _add_results_file_arguments(parser)
    parser.add_argument("--noise", type=noise_levels, default="quick",
                        help="'quick' (3 levels), 'full' (11: translation and rotation alone and combined), "
                             "or ';'-separated levels, each 't_mm,r_deg' (isotropic Gaussian sigmas >= 0; 'nan' makes "
                             "a deliberately broken estimator whose poses are NaN, to test that invalid estimates are "
                             "counted) or 'family:level', an error of exactly that size [mm or deg] in one component: "
                             "ray (along the camera ray), lateral (across it), rot_x, rot_y, rot_z (about the model's "
                             "axes), rot_close, rot_approach (about the grasp's closing / approach axis), or parts "
                             "joined by '+' (e.g. 'ray+rot_close:10')")
    parser.add_argument("--checkpoint", help="T6D-Direct checkpoint for the t6d estimator (default: the shipped one)")
    parser.add_argument("--depth-noise", choices=["kinect", "off"], default="kinect",
                        help="depth-sensor noise on the estimator's depth images (sim.depth_noise; part of the "
                             "episode key): a Kinect-like sensor (default) or exact rendered depth")
    parser.add_argument("--rgb-noise", type=rgb_noise_choice, default="d435",
                        help="colour-sensor noise on the estimator's RGB images (sim.rgb_noise; part of the episode "
                             "key): a RealSense D435-like colour camera (default), 'd435+jpeg:Q' with JPEG "
                             "compression at quality Q, or 'off' (the exact render)")
    parser.add_argument("--score-threshold", type=finite_float(0.0), default=None,
                        help="the t6d estimator keeps detections with at least this class probability (default: "
                             "the shipped checkpoint's card value, made by the rule its score_threshold_rule "
                             "states; 0.5 for a --checkpoint)")
    parser.add_argument("--models-dir", help="object models (default $T6D_MODELS_DIR, else the stand-ins)")
    _add_machine_arguments(parser)


def _add_machine_arguments(parser: argparse.ArgumentParser) -> None:
    """What runs the episodes: the robot and gripper, the workers and backend, the torch device."""
    parser.add_argument("--robot", type=robot_choice, default="floating", metavar="floating|panda",
                        help="what carries the gripper: nothing (a free-floating hand, the default) or the Franka "
                             "Panda (differential IK; needs MuJoCo Menagerie)")
    parser.add_argument("--gripper", type=gripper_choice, default="2f85", metavar="|".join(GRIPPER_MODELS),
                        help="the gripper's model: the Robotiq 2F-85 (adaptive, the default) or the Franka Hand "
                             "(franka_hand: rigid parallel fingers, 2 x 40 mm, 70 N; from MuJoCo Menagerie's Panda), "
                             "on either robot, each with its own grasp sets")
    parser.add_argument("--gripper-source", choices=GRIPPER_CHOICES, default=None,
                        help="where the gripper's model comes from: Menagerie's ('auto', the default: when "
                             "MENAGERIE_ROOT or the mujoco_menagerie package has it, else the built-in parallel jaw "
                             "made to its figures; 'menagerie': or an error) or the built-in one")
    parser.add_argument("--workers", type=positive_int, default=2,
                        help="worker processes (local backend; ray without --ray-address: a new local instance's CPUs)")
    parser.add_argument("--backend", choices=["local", "ray"], default="local",
                        help="ray: the episodes on a Ray cluster, one worker per CPU (sim.ray_pool; docs/ray.md)")
    parser.add_argument("--ray-address", help="join this Ray cluster, HOST:PORT (default: a new local instance on "
                                              "127.0.0.1)")
    parser.add_argument("--device", default="cpu", help="torch device of the t6d estimator")
    parser.add_argument("--no-progress", action="store_true")


def _add_results_file_arguments(parser: argparse.ArgumentParser) -> None:
    """BOP19 results files: export's ``--bop19-out`` and ``--errors-*``, the options of ``--estimator
    errors:RESULTS.csv`` (t6d.error_transfer)."""
    from t6d.error_transfer import DRAWS, FRAMES

    parser.add_argument("--bop19-out", metavar="CSV",
                        help="with export: also run the one --estimator named on the exported frames and write its "
                             "BOP19 results CSV here (any estimator: oracle, noisy, t6d+depth, a plug-in ...), "
                             "for bop_toolkit, t6d eval or --estimator errors:CSV")
    g = parser.add_argument_group("real-image errors (--estimator errors:RESULTS.csv, a BOP19 results file)")
    g.add_argument("--errors-gt", metavar="SPLIT_DIR",
                   help="the BOP split the results were computed on (<scene_id>/scene_gt.json, scene_camera.json, "
                        "scene_gt_info.json for visibility); each estimate is matched to its ground truth as BOP "
                        "does, and an episode applies one entry's error to its true pose")
    g.add_argument("--errors-models", metavar="MODELS_INFO",
                   help="the split's models_info.json (default SPLIT_DIR/../models/models_info.json when present): "
                        "objects whose diameter there is not the benchmark model's are another dataset's, not used")
    g.add_argument("--errors-draw", choices=DRAWS, default="visibility",
                   help="which entry an episode draws: from the visibility bin of the benchmark's own object "
                        "(default), any entry of the object, or the entry of the episode's own image (scene_id = "
                        "obj_id, im_id = seed, as t6d bench export writes them)")
    g.add_argument("--errors-frame", choices=FRAMES, default="hybrid",
                   help="how an error is applied: rotation in the object frame and translation in the camera "
                        "frame (hybrid, default), both in the object frame, or both in the camera frame")
    g.add_argument("--errors-per-frame", action="store_true",
                   help="a new draw at every frame of a closed loop (default: one draw per attempt)")
    g.add_argument("--errors-score-threshold", type=finite_float(0.0), default=None, metavar="S",
                   help="drop estimates scored below S before matching (default: none, as BOP)")


def _transfer_options(args: argparse.Namespace, parsed):
    """The ``errors:`` estimators' options (``TransferOptions``), or None without one; ``_Refused``
    when the options and the estimators do not go together."""
    from t6d.estimators.transferred import TransferOptions

    given = [f"--errors-{n}" for n in ("models", "per-frame", "score-threshold")
             if getattr(args, "errors_" + n.replace("-", "_")) not in (None, False)]
    given += [f"--errors-{n}" for n, default in (("draw", "visibility"), ("frame", "hybrid"))
              if getattr(args, "errors_" + n) != default]
    if not any(p.kind == "errors" for p in parsed):
        if args.errors_gt or given:
            raise _Refused(f"{', '.join((['--errors-gt'] if args.errors_gt else []) + given)}: options of "
                           "--estimator errors:RESULTS.csv, which is not among the estimators")
        return None
    if not args.errors_gt:
        raise _Refused("--estimator errors:RESULTS.csv needs --errors-gt SPLIT_DIR: the BOP split its rows were "
                       "computed on (scene_gt.json per scene)")
    return TransferOptions(args.errors_gt, args.errors_models, args.errors_draw, args.errors_frame,
                           bool(args.errors_per_frame), args.errors_score_threshold)


def noise_levels(text: str) -> tuple:
    """``--noise``: ``quick``, ``full`` or ``;``-separated levels, each ``t_mm,r_deg`` (the
    isotropic Gaussian's sigmas) or ``family:level`` (a structured family of
    ``t6d.estimators.NOISE_FAMILIES`` or a ``+`` combination, and its error [mm or deg]) -> the
    noise levels, or an ``argparse.ArgumentTypeError`` saying what is wrong (argparse prints it
    in one line)."""
    from benchmark.grid import DEFAULT_NOISE_LEVELS, QUICK_NOISE_LEVELS
    from t6d.estimators import parse_noise_family

    if text == "quick":
        return QUICK_NOISE_LEVELS
    if text == "full":
        return DEFAULT_NOISE_LEVELS
    levels = []
    for level in (part.strip() for part in text.split(";") if part.strip()):
        if ":" in level:
            family, _, value = level.partition(":")
            try:
                family = "+".join(parse_noise_family(family))
                size = float(value)
            except ValueError as e:
                raise argparse.ArgumentTypeError(f"{level!r}: {e}" if "family" in str(e) else
                                                 f"a structured level is 'family:number', found {level!r}") from None
            if not math.isfinite(size) or size < 0:
                raise argparse.ArgumentTypeError(f"a noise level must be finite and >= 0, found {level!r}")
            levels.append((family, size))
            continue
        values = level.split(",")
        try:
            sigmas = tuple(float(v) for v in values)
        except ValueError:
            sigmas = ()
        if len(sigmas) != 2:
            raise argparse.ArgumentTypeError(f"each level is 't_mm,r_deg' (two numbers) or 'family:level' (e.g. "
                                             f"ray:10, rot_close:15), found {level!r}; or use quick or full")
        if any(math.isinf(v) or v < 0 for v in sigmas):
            raise argparse.ArgumentTypeError(f"noise sigmas must be finite and >= 0 (or nan), found {level!r}")
        levels.append(sigmas)
    if not levels:
        raise argparse.ArgumentTypeError(f"expected quick, full or 't_mm,r_deg;family:level;...', found {text!r}")
    return tuple(levels)


class _Refused(Exception):
    """A bad combination of arguments: its one line, then exit status 2."""


def run(args: argparse.Namespace) -> int:
    from benchmark.report import terminal_table
    from envs.errors import EnvsError
    from sim.errors import SimError
    from t6d.errors import T6DError

    if args.action == "tasks":  # cli.tasks: finished runs of several tasks
        from cli.tasks import run as run_tasks

        return run_tasks(args)
    if args.action == "show":  # cli.recordings: one episode's recording
        from cli.recordings import run as run_show

        return run_show(args)
    if args.action == "leaderboard" or args.folders:  # cli.leaderboard: the records of finished runs
        from cli.leaderboard import run as run_leaderboard

        return run_leaderboard(args)
    args.out = "runs/bench" if args.out is None else args.out
    if args.list_estimators:
        return _list_estimators()
    try:
        parsed, names, displays = _checked_estimators(args)
    except (_Refused, ValueError, T6DError) as e:
        print(f"t6d bench: {e}", file=sys.stderr)
        return 2
    writable_folder(args.out)
    start = time.perf_counter()
    try:
        summary = _run_grid(args, parsed, names, displays)
    except (_Refused, KeyError, SimError, T6DError, EnvsError) as e:
        print(f"t6d bench: {e}", file=sys.stderr)
        return 2
    if summary is None:  # export
        return 0
    print(terminal_table(summary))
    print(f"{time.perf_counter() - start:.0f} s; report: {args.out}/report.md")
    return 0


def _checked_estimators(args: argparse.Namespace):
    """The estimators named (parsed), their names and plug-in labels, after every check that needs
    no object library: the gripper's source, the scenario (``args.scenario``, made from the options
    its types declare: ``benchmark.scenarios.registry``) and what the action needs of it, the
    estimators themselves, what a replay and the Panda need. ``_Refused`` or ``ValueError`` in one
    line otherwise."""
    from benchmark.grid import BUILTIN_KINDS
    from t6d.estimators import check_known, parse_estimator_name

    from benchmark.scenarios.registry import scenario_from_args

    args.gripper_source = gripper_source(args)
    args.gripper_model = args.gripper[0]
    if args.gripper_model != "2f85" and args.gripper_source == "builtin":
        raise _Refused(f"--gripper-source builtin is the 2F-85's stand-in: the {args.gripper_model} comes from "
                       "Menagerie (--gripper-source auto or menagerie)")
    args.scenario = scenario = scenario_from_args(args)
    problem = _action_problem(args, scenario)
    if problem:
        raise _Refused(problem)
    estimator_names = args.estimator if args.estimator is not None else ("oracle" if args.study else "oracle,noisy")
    names = [k.strip() for k in estimator_names.split(",") if k.strip()]
    if not names:
        raise _Refused("--estimator is empty; choose from oracle, noisy, t6d, a plug-in, bop:CSV, remote:URL")
    parsed = [check_known(parse_estimator_name(n), builtin=BUILTIN_KINDS) for n in names]
    displays = _check_sources(parsed, args.estimator_arg)
    args.transfer = _transfer_options(args, parsed)
    if (scenario.loop.closed or scenario.motion.moves) and any(p.kind == "bop" for p in parsed):
        raise _Refused("a bop: replay holds one pose per exported (still) episode: --loop closed and --motion need a "
                       "live estimator (a plug-in, or remote: served by t6d serve)")
    if args.robot == "panda" and not _panda_found():
        raise _Refused("--robot panda needs MuJoCo Menagerie's franka_emika_panda (there is no built-in Panda): "
                       "export MENAGERIE_ROOT=/path/to/mujoco_menagerie, or use --robot floating")
    return parsed, names, displays


def _checkpoint(args: argparse.Namespace, parsed, library, obj_ids) -> tuple[str, float]:
    """The T6D-Direct checkpoint and score threshold of the ``t6d`` estimators (``--checkpoint``,
    else the shipped one when it knows the objects, at its card's threshold); ("", 0.5) without one."""
    checkpoint, score_threshold = "", 0.5 if args.score_threshold is None else args.score_threshold
    if not any(p.kind == "t6d" for p in parsed):
        return checkpoint, score_threshold
    checkpoint = args.checkpoint
    if not checkpoint:
        from t6d.shipped import shipped_checkpoint_for, shipped_score_threshold

        checkpoint = str(shipped_checkpoint_for({i: library.by_id(i).name for i in obj_ids}))
        if args.score_threshold is None:
            score_threshold = shipped_score_threshold()
        print(f"t6d: the shipped checkpoint {checkpoint}, score threshold {score_threshold:g}"
              + (" (its card's)" if args.score_threshold is None else ""))
    if any(p.zoom for p in parsed):  # refused before any episode, as the estimator would
        from t6d.checkpoint import read_config
        from t6d.estimators.network import zoom_crops_for

        zoom_crops_for(read_config(checkpoint))
    return checkpoint, score_threshold


def _seeds(args: argparse.Namespace) -> list[int]:
    if args.seeds is None:
        from benchmark.tolerance_study import study_seed_count

        args.seeds = study_seed_count() if args.study else 2
    if args.seed_offset + args.seeds > BENCH_SEED_LIMIT:
        raise _Refused(f"seeds {args.seed_offset} .. {args.seed_offset + args.seeds - 1} pass the benchmark's limit "
                       f"{BENCH_SEED_LIMIT - 1} (larger seeds are training data's)")
    return list(range(args.seed_offset, args.seed_offset + args.seeds))


def _specs(args: argparse.Namespace, estimators, obj_ids, seeds) -> list:
    """The grid's episodes: the estimators on the scenario's scenes (``benchmark.grid.build_grid``)."""
    from benchmark.grid import build_grid

    return build_grid(estimators, obj_ids, seeds, depth_noise=args.depth_noise, rgb_noise=args.rgb_noise,
                      scenario=args.scenario)


def _run_grid(args: argparse.Namespace, parsed, names, displays) -> dict | None:
    """Build the grid and run it (or the study, or the export: None); the summary."""
    from benchmark.grid import estimator_specs
    from envs.robots.gripper import resolve_gripper
    from sim.objects import ObjectLibrary

    library = ObjectLibrary.load(args.models_dir) if args.models_dir else ObjectLibrary.from_env()
    obj_ids = library.select(args.objects)
    checkpoint, score_threshold = _checkpoint(args, parsed, library, obj_ids)
    bases = {p.base for p in parsed}
    # The oracle is the reference every other estimator is read against: always on the same seeds.
    estimators = estimator_specs(args.noise if "noisy" in bases else (), checkpoint=checkpoint,
                                 score_threshold=score_threshold, names=tuple(names),
                                 plugin_args=tuple(args.estimator_arg), displays=displays,
                                 transfer_args=args.transfer.as_args() if args.transfer else ())
    seeds = _seeds(args)
    _warn_rows_outside(parsed, obj_ids, seeds)
    _check_transfers(parsed, args.transfer, library, obj_ids)
    specs = _specs(args, estimators, obj_ids, seeds)
    from cli.recordings import record_choice

    try:
        record = record_choice(args, specs)
    except ValueError as e:
        raise _Refused(str(e)) from None
    if args.scenario.loop.camera == "wrist":
        from envs.robots.wrist_camera import wrist_mount

        wrist_mount(args.gripper_model)
    if args.action == "export":
        from benchmark.export import export_episodes

        exported = _exported_estimator(args, estimators)
        export_episodes(args.out, obj_ids, seeds, models_dir=args.models_dir, depth_noise=args.depth_noise,
                        robot=args.robot, gripper=args.gripper_source, gripper_model=args.gripper_model,
                        rgb_noise=args.rgb_noise,
                        estimator=exported, bop19_out=args.bop19_out)
        if exported is not None:
            print(f"{exported.label}: BOP19 results {args.bop19_out}")
        print(f"exported {len(obj_ids) * len(seeds)} episodes to {args.out} (BOP split 'test': scene_id = obj_id, "
              f"im_id = seed)")
        return None
    gripper = resolve_gripper(args.gripper_source, hand=args.gripper_model)  # the fallback warning, once, before the run
    if any(s.uses_latency for s in specs):
        specs = _with_latency(specs, args)
    run_kwargs = dict(workers=args.workers, backend=args.backend, models_dir=args.models_dir, device=args.device,
                      ray_address=args.ray_address, progress=not args.no_progress, robot=args.robot,
                      gripper=gripper.kind, gripper_model=args.gripper_model, library=library, record=record)
    where = f"({library.source}); robot {args.robot}, gripper {gripper.label}; {args.workers} workers"
    if args.study:
        return _run_study(args, obj_ids, seeds, specs, where, run_kwargs)
    from benchmark.run import run_benchmark

    grid = args.scenario.scene.describe_grid(len(estimators), obj_ids, len(seeds), args.scenario.task)
    print(f"{grid} {where}, {args.backend} backend")
    return run_benchmark(specs, args.out, **run_kwargs)


def _run_study(args: argparse.Namespace, obj_ids, seeds, specs, where: str, run_kwargs: dict) -> dict:
    from benchmark.tolerance_study import planned_episodes, run_tolerance_study

    sizes = (f"{planned_episodes(1, len(seeds))} episodes ({len(seeds)} piles of a pool of {len(obj_ids)}; no "
             "families on a pile the oracle's grasp did not lift)" if args.scenario.scene.many_objects else
             f"{planned_episodes(len(obj_ids), len(seeds))} episodes ({len(obj_ids)} objects x {len(seeds)} "
             "seeds; no families for an object the oracle never lifts)")
    print(f"tolerance study: at most {sizes}"
          + (f", and {sum(s.estimator.kind != 'oracle' for s in specs)} of --estimator {args.estimator}"
             if args.estimator else "") + f" {where}")
    return run_tolerance_study(args.out, obj_ids, seeds, depth_noise=args.depth_noise, rgb_noise=args.rgb_noise,
                               scenario=args.scenario, extra_specs=specs if args.estimator else [], **run_kwargs)


def _with_latency(specs, args: argparse.Namespace):
    """The specs with their estimators' latency: ``--latency-ms``, or measured (``benchmark.latency``),
    said in one line per estimator."""
    from benchmark.latency import resolve_latencies
    from benchmark.worker import init_worker

    if args.latency_ms is None:
        init_worker(args.models_dir, args.device, 1, args.robot, args.gripper_source, gripper_model=args.gripper_model)
    specs, latency = resolve_latencies(specs, args.out, fixed_ms=args.latency_ms)
    how = "fixed (--latency-ms)" if args.latency_ms is not None else f"measured (summary.json of {args.out})"
    print("latency " + how + ": " + ", ".join(f"{label} {ms:g} ms" for label, ms in latency.items()))
    return specs


def _exported_estimator(args: argparse.Namespace, estimators):
    """The estimator whose results ``export --bop19-out`` writes: the one ``--estimator`` named (the
    grid prepends the oracle; it is that one only when named); None without ``--bop19-out``."""
    if not args.bop19_out:
        return None
    named = [e for e in estimators if e.kind != "oracle"] or estimators
    if len(named) != 1:
        raise _Refused(f"--bop19-out writes one estimator's results: name exactly one with --estimator "
                       f"(found {', '.join(e.label for e in named)})")
    return named[0]


def _action_problem(args: argparse.Namespace, scenario) -> str | None:
    """What the action (``export``, ``--study``) cannot do with ``scenario`` (one line), or None: the
    scenario's own rules were checked when it was made."""
    if args.bop19_out and args.action != "export":
        return "--bop19-out is export's (t6d bench export --estimator SPEC --bop19-out CSV)"
    if args.bop19_out and args.estimator is None:
        return "export --bop19-out needs the estimator whose results it writes: --estimator SPEC"
    if args.action == "export" and not scenario.still_single_frame:
        return ("export writes still single-object episodes, one frame each (scene_id = obj_id, im_id = seed): "
                "use --scene single, --loop open, --motion none")
    if args.study and not scenario.task.single_attempt:
        return f"--study tolerance runs single attempts (--task pick), not --task {scenario.task.name}"
    if args.study and (scenario.loop.closed or scenario.motion.moves):
        return "--study tolerance runs open-loop episodes of a still target (not --loop closed or --motion)"
    return None


def _panda_found() -> bool:
    from envs.errors import MenagerieNotFoundError
    from envs.robots.menagerie import FRANKA_PANDA, resolve_robot_folder

    try:
        resolve_robot_folder(FRANKA_PANDA)
    except MenagerieNotFoundError:
        return False
    return True


def _list_estimators() -> int:
    from benchmark.grid import BUILTIN_KINDS
    from t6d.estimators.plugins import ENTRY_POINT_GROUP, registered_estimators

    print("built-in: " + ", ".join(BUILTIN_KINDS) + " (each optionally +depth or +depth_box)")
    registered = registered_estimators()
    print(f"registered ({ENTRY_POINT_GROUP}): " + (", ".join(f"{n} ({ep.value})" for n, ep in sorted(registered.items()))
                                                   or "none"))
    print("also: package.module:factory, bop:results.csv, remote:tcp://HOST:PORT")
    return 0


def _check_sources(names, plugin_args: list[str]) -> dict[str, str]:
    """Check every non-built-in estimator of ``names`` (parsed, ``t6d.estimators.EstimatorName``)
    before the run, so a bad one is one line at the start: a plug-in is built once (its ``name``
    becomes the label), a CSV is read, a server asked for its name. Returns base name -> label
    for the plug-ins that have a name."""
    from t6d.estimators import parse_estimator_args
    from t6d.estimators.bop_replay import BopReplayEstimator
    from t6d.estimators.plugins import load_plugin, plugin_label
    from t6d.estimators.remote import RemoteEstimator

    kwargs = parse_estimator_args(plugin_args)
    displays = {}
    for name in names:
        if name.kind == "plugin":
            estimator = load_plugin(name.source, **kwargs)
            try:
                label = plugin_label(estimator, name.source)
            finally:
                estimator.close()
            if label != name.source:
                displays[name.base] = label
        elif name.kind == "bop":
            BopReplayEstimator(name.source)
        elif name.kind == "remote":
            RemoteEstimator(name.source).close()
    return displays


def _check_transfers(names, options, library, obj_ids: list[int]) -> None:
    """Build each ``errors:`` estimator's pool once before the run (``t6d.error_transfer.ErrorPool``):
    a file with no usable row for ``obj_ids`` is a one-line error; the rows not used are said in one
    line per kind, and the pool in one line."""
    from t6d.estimators.transferred import TransferredErrorEstimator

    for name in names:
        if name.kind != "errors":
            continue
        pool = TransferredErrorEstimator(name.source, library=library, **vars(options)).pool
        pool.check_usable(obj_ids)
        for line in pool.problem_lines():
            print(f"t6d bench: warning: {name.source}: {line} (not used)", file=sys.stderr)
        stats = [s for s in pool.summary() if s["obj_id"] in obj_ids]
        print(f"errors:{name.source} against {options.gt}: {pool.images} images, "
              f"{sum(s['instances'] for s in stats)} instances of {len(stats)} of the {len(obj_ids)} objects, "
              f"{sum(s['misses'] for s in stats)} misses, {sum(s['false_positives'] for s in stats)} false positives "
              f"(not applied); draw {options.draw}, frame {options.frame}")
        missing = sorted(set(obj_ids) - {s["obj_id"] for s in stats})
        if missing:
            print(f"t6d bench: warning: {name.source}: no entry for objects {missing}: their episodes get no "
                  "detection", file=sys.stderr)


def _warn_rows_outside(names, obj_ids: list[int], seeds: list[int]) -> None:
    """One line on stderr per replayed CSV (of ``names``, parsed) with rows of images outside
    this grid (their line numbers): they are not used, and not silently."""
    from t6d.estimators.bop_replay import BopReplayEstimator

    frames = {(o, s) for o in obj_ids for s in seeds}
    for name in names:
        if name.kind != "bop":
            continue
        source = name.source
        lines = BopReplayEstimator(source).rows_outside(frames)
        if lines:
            shown = ", ".join(map(str, lines[:10])) + (f" and {len(lines) - 10} more" if len(lines) > 10 else "")
            print(f"t6d bench: warning: {source}: {len(lines)} rows of images outside this grid "
                  f"(scene_id = obj_id in {sorted(obj_ids)}, im_id = seed in {seeds[0]}..{seeds[-1]}) are not used: "
                  f"lines {shown}", file=sys.stderr)
