"""``t6d serve``: serve any estimator over ZeroMQ (``t6d.estimators.remote``) for ``--estimator
remote:tcp://HOST:PORT`` -- a GPU model in its own environment or on another machine drives
the benchmark, closed loop included.

    t6d serve --estimator noisy --estimator-arg translation_sigma_mm=10 --port 5577
    t6d serve --estimator my_lab.adapter:make --estimator-arg weights=/ckpt.pt --host 0.0.0.0

Binds the loopback address (127.0.0.1) unless ``--host`` says otherwise; never unpickles
anything. A served oracle receives ground truth only because the benchmark's client sends it
(``uses_ground_truth``); a learned model never does.
"""

from __future__ import annotations

import argparse
import sys

from cli.args import int_range


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from t6d.estimators.remote import DEFAULT_PORT

    parser.add_argument("--estimator", required=True,
                        help="oracle, noisy, t6d (--checkpoint), a plug-in 'package.module:factory' or registered "
                             "name, bop:CSV; optionally +depth or +depth_box")
    parser.add_argument("--estimator-arg", action="append", default=[], metavar="KEY=VALUE",
                        help="keyword argument of the estimator (repeatable; Python literals, else strings), e.g. "
                             "translation_sigma_mm=10 for noisy")
    parser.add_argument("--checkpoint", help="T6D-Direct checkpoint of the t6d estimator")
    parser.add_argument("--models-dir", help="object models of the +depth refiner (default $T6D_MODELS_DIR)")
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default: loopback only)")
    parser.add_argument("--port", type=int_range(0, 65536), default=DEFAULT_PORT, help="TCP port (0: a free one)")


def run(args: argparse.Namespace) -> int:
    from t6d.errors import T6DError
    from t6d.estimators import make_estimator, parse_estimator_args
    from t6d.estimators.remote import serve

    try:
        kwargs = parse_estimator_args(args.estimator_arg)
        if args.checkpoint:
            kwargs["model"] = args.checkpoint
        if "+depth" in args.estimator:
            from sim.objects import ObjectLibrary

            kwargs["library"] = ObjectLibrary.load(args.models_dir) if args.models_dir else ObjectLibrary.from_env()
        estimator = make_estimator(args.estimator, **kwargs)
    except (T6DError, ValueError, TypeError) as e:
        print(f"t6d serve: {e}", file=sys.stderr)
        return 2

    served = served_name(args.estimator, estimator)

    def ready(endpoint: str) -> None:
        print(f"serving {served} on {endpoint}", flush=True)

    try:
        serve(estimator, host=args.host, port=args.port, ready=ready)
    except KeyboardInterrupt:
        pass
    except Exception as e:  # zmq.ZMQError: address in use, bad host
        print(f"t6d serve: cannot serve on {args.host}:{args.port}: {e}", file=sys.stderr)
        return 2
    finally:
        estimator.close()
    return 0


def served_name(spec: str, estimator) -> str:
    """What the banner says is served: the estimator's own ``name`` when it says more than the
    spec (``noisy 10 mm / 2 deg``; wrapped in ``+depth``, the inner one's), else the spec."""
    from t6d.estimators.names import split_refine

    base, refine = split_refine(spec)
    inner = getattr(estimator, "inner", estimator)
    name = getattr(inner, "name", None)
    if not isinstance(name, str) or not name or name == base:
        return spec
    return name + (f" +{refine}" if refine else "")
