"""The one command-line convention every stage and tool shares.

A stage module is a thin shell::

    def run(ctx: StageContext) -> None:
        ...  # read ctx.path(paths.X), call the core, write atomically

    def main(argv=None):
        stage_main("split", __doc__, run, argv)

`stage_main` gives every stage the same flags (`--params`, `--out-root`, `--campaign` where
the stage reads the campaign, `--debug`), prints `--help` and exits, refuses unknown flags,
turns a domain error (bad input, bad params: a ValueError or a missing file) into one line
`stage: message` with exit status 2, and a Ctrl-C into exit status 130, both without a
traceback. `--debug` (or PIPELINE_DEBUG=1) shows the traceback.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from pipeline.core.base.params import Params, load_params

# Errors that mean "the input or the params are wrong", not "the code is wrong".
DOMAIN_ERRORS: tuple[type[BaseException], ...] = (
    ValueError,
    FileNotFoundError,
    NotADirectoryError,
    IsADirectoryError,
    PermissionError,
)
EXIT_DOMAIN_ERROR = 2
EXIT_INTERRUPTED = 130


@dataclass(frozen=True)
class StageContext:
    """What a stage needs to know about this run: its params, where to read and write."""

    stage: str
    params: Params
    root: Path  # processed/, reports/, models/ live under this folder
    campaign: Path  # the campaign folder (params data.campaign unless --campaign)
    args: argparse.Namespace

    def path(self, relative: str | Path) -> Path:
        """A path of pipeline.core.base.paths under this run's root."""
        return self.root / relative


def debug_enabled(args: argparse.Namespace | None = None) -> bool:
    return bool(getattr(args, "debug", False)) or os.environ.get("PIPELINE_DEBUG", "") not in (
        "",
        "0",
    )


def parser(prog: str, doc: str | None) -> argparse.ArgumentParser:
    """An argument parser with the module docstring as its help text; ``prog`` is the
    module's dotted name (``pipeline.tools.doctor``) or a stage's name (``ingest``)."""
    module = prog if "." in prog else f"pipeline.stages.{prog}"
    return argparse.ArgumentParser(
        prog=f"python -m {module}",
        description=(doc or "").strip(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def add_debug(ap: argparse.ArgumentParser) -> None:
    ap.add_argument(
        "--debug", action="store_true", help="show the traceback of an error (or PIPELINE_DEBUG=1)"
    )


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def run_guarded(name: str, fn: Callable[[], int | None], debug: bool) -> int:
    """Run fn; a domain error or a disk fault (full, read-only, no permission) prints one
    line `name: message` (exit 2), Ctrl-C exits 130. Folder outputs begun and not committed
    are abandoned (their temporary siblings removed) on every exit path."""
    from pipeline.core.base.files import abandon_open_outputs, fault_of_run

    try:
        rc = fn()
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except DOMAIN_ERRORS as exc:
        if debug:
            raise
        print(f"{name}: {_one_line(exc)}", file=sys.stderr)
        return EXIT_DOMAIN_ERROR
    except Exception as exc:
        fault = fault_of_run(exc)  # names the output being written, before it is abandoned
        if debug or fault is None:
            raise
        print(f"{name}: {_one_line(fault)}", file=sys.stderr)
        return EXIT_DOMAIN_ERROR
    finally:
        abandon_open_outputs()
    return int(rc or 0)


def add_part_arguments(ap: argparse.ArgumentParser, extra: tuple[str, str] | None = None) -> None:
    """The flags of a stage that runs per recording (recordings/<rec>/dvc.yaml) and then once for
    the campaign-wide report: `--recording NAME` or `--report` (or `extra`: a campaign-wide
    first part, `--logs` for ingest, `--offsets` for sync)."""
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--recording", metavar="NAME", help="this recording's share only")
    g.add_argument(
        "--report", action="store_true", help="the campaign-wide report from every recording's"
    )
    if extra is not None:
        g.add_argument(f"--{extra[0]}", action="store_true", help=extra[1])


def stage_main(
    stage: str,
    doc: str | None,
    run: Callable[[StageContext], None],
    argv: Sequence[str] | None = None,
    *,
    uses_campaign: bool = False,
    add_arguments: Callable[[argparse.ArgumentParser], None] | None = None,
) -> None:
    """Parse the stage's command line, load params, run it; exits with the stage's status.
    ``stage``: a stage's name, or a tool's dotted module (its last part names it in errors)."""
    ap = parser(stage, doc)
    stage = stage.rpartition(".")[2]
    ap.add_argument(
        "--params",
        type=Path,
        default=Path("params.yaml"),
        help="params file (default: params.yaml)",
    )
    ap.add_argument(
        "--out-root",
        type=Path,
        default=Path("."),
        help="folder that holds processed/, reports/, models/ (default: .)",
    )
    if uses_campaign:
        ap.add_argument(
            "--campaign", type=Path, default=None, help="campaign folder (default: data.campaign)"
        )
    add_debug(ap)
    if add_arguments is not None:
        add_arguments(ap)
    args = ap.parse_args(argv)

    def go() -> None:
        from pipeline.core.base.files import set_output_roots
        from pipeline.core.base.names import check_name

        if getattr(args, "recording", None) is not None:
            check_name(args.recording, "recording", "--recording")
        # Every write stays under the out-root, the working folder (logs/, raw/) or a folder
        # the command line names as an output (a tool's --out / --work).
        named = [getattr(args, k, None) for k in ("out", "work")]
        named = [Path(args.out_root) / v for v in named if isinstance(v, (str, Path))]
        set_output_roots(args.out_root, Path.cwd(), *named)
        try:
            params = load_params(args.params)
            campaign = getattr(args, "campaign", None) or Path(params.data.campaign)
            run(StageContext(stage, params, args.out_root, Path(campaign), args))
        finally:
            set_output_roots()  # a library caller after this stage (the tests) is not confined

    rc = run_guarded(stage, go, debug_enabled(args))
    if rc:
        sys.exit(rc)
