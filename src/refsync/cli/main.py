"""The ``refsync`` command: a thin layer over the Python API.

Errors: bad input prints one line ``refsync: error: ...`` and exits 2; a failure at run time
prints one line and exits 1; ``--debug`` (before the command name) shows the traceback.
"""
from __future__ import annotations

import importlib
import importlib.util
import sys

import click

from .. import __version__, interrupt
from ..errors import InputError, RefsyncError

# Each command lives in its own module refsync.cli.<module> as a click command named ``command``.
COMMANDS = [
    ("orbit", "orbit"),
    ("basin", "basin"),
    ("simulate", "simulate"),
    ("bench", "bench"),
    ("prevalence", "prevalence"),
    ("costs", "costs"),
    ("reproduce", "reproduce"),
    ("sweep", "sweep"),
    ("sweep-plot", "sweep_plot"),
    ("check-config", "check_config"),
    ("design", "design"),
]
# One line each for `refsync --help` (click would cut a docstring at its first period,
# "Regenerate the paper's Fig.").
SHORT_HELP = {
    "orbit": "Synchronized orbit: period, cut-out state, stability.",
    "basin": "Which initial temperatures synchronize, and how fast.",
    "simulate": "Simulate trajectories, with or without switching noise.",
    "bench": "Kernel speed in events per second, compile time apart.",
    "prevalence": "A synchronization measure f(eps), with confidence intervals.",
    "costs": "Compressor starts, pressure, food temperatures, with CIs.",
    "reproduce": "The paper's Fig. 4 and f(eps), with a report of each claim.",
    "sweep": "f(eps) over a grid, on a Dask cluster, into a resumable store.",
    "sweep-plot": "Plot f against eps from a sweep's store.",
    "check-config": "Check a plant file and print the plant it describes.",
    "design": "Compare remedies against synchronization by what they cost.",
}


class LazyGroup(click.Group):
    """Imports a command's module only when that command runs (keeps ``--help`` fast)."""

    def list_commands(self, ctx):
        return [name for name, module in COMMANDS if _module_exists(module)]

    def resolve_command(self, ctx, args):
        name = args[0] if args else None
        if name and not name.startswith("-") and self.get_command(ctx, name) is None:
            from ..validation import suggestion
            hint = suggestion(name, self.list_commands(ctx))
            raise click.UsageError(
                f"no such command {name!r}" + (f"; did you mean {hint!r}?" if hint else "")
                + f" (commands: {', '.join(self.list_commands(ctx))})", ctx)
        return super().resolve_command(ctx, args)

    def get_command(self, ctx, name):
        for cmd_name, module in COMMANDS:
            if cmd_name == name and _module_exists(module):
                cmd = importlib.import_module(f"refsync.cli.{module}").command
                if cmd.short_help is None and name in SHORT_HELP:
                    cmd.short_help = SHORT_HELP[name]
                return cmd
        return None


def _module_exists(module: str) -> bool:
    return importlib.util.find_spec(f"refsync.cli.{module}") is not None


# show_default: every command's --help shows each option's default (inherited by the
# commands' contexts).
@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"],
                                              "show_default": True})
@click.option("--debug", is_flag=True, help="Show tracebacks on errors.")
@click.version_option(version=__version__, package_name="refsync")
@click.pass_context
def cli(ctx, debug):
    """refsync: stochastic analysis of synchronization in supermarket refrigeration systems."""
    ctx.ensure_object(dict)
    ctx.obj["debug"] = debug


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    debug = "--debug" in argv
    interrupt.install()
    from ..process import tune
    tune()  # freed memory reused, fewer cycle collections (refsync.process)
    try:
        # make_context + invoke rather than cli.main, which turns KeyboardInterrupt into a
        # bare Abort (losing the message of an interrupted sweep) and prints a blank line.
        with cli.make_context("refsync", argv) as ctx:
            from ..forked import check_switches
            from ..process import check_switches as check_process_switches
            check_switches()  # REFSYNC_PLOT_FORK=yes fails now, not after the computation
            check_process_switches()  # REFSYNC_NUMBA_LEAN_IMPORT, before numba's import
            cli.invoke(ctx)
    except click.exceptions.Abort:
        _aborted("aborted")
    except click.exceptions.NoSuchOption as exc:
        _fail(f"{exc.format_message()}", 2, debug)
    except click.exceptions.UsageError as exc:
        msg = exc.format_message().replace("\n", " ")
        # Name the subcommand whose usage was wrong ("sweep: ..."), not the group itself.
        if exc.ctx is not None and exc.ctx.parent is not None and exc.ctx.info_name:
            msg = f"{exc.ctx.info_name}: {msg}"
        _fail(msg, 2, debug)
    except click.exceptions.ClickException as exc:
        _fail(exc.format_message().replace("\n", " "), exc.exit_code or 1, debug)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except InputError as exc:
        _fail(str(exc), 2, debug)
    except RefsyncError as exc:
        _fail(str(exc), 1, debug)
    except interrupt.Interrupted as exc:
        _aborted(str(exc))
    except KeyboardInterrupt:
        _aborted("aborted")
    except BrokenPipeError:
        sys.exit(1)
    except Exception as exc:  # a bug: still one line unless --debug
        _fail(f"internal error: {type(exc).__name__}: {exc} (rerun with --debug for the traceback)",
              1, debug)
    return 0


def _aborted(message: str):
    """Ctrl-C: one line, exit 130 (128 + SIGINT, as a shell reports it)."""
    # On a terminal the line starts after the echoed ^C and any progress bar.
    lead = "\n" if sys.stderr.isatty() else ""
    click.echo(f"{lead}refsync: {message}", err=True)
    sys.exit(130)


def _fail(message: str, code: int, debug: bool):
    if debug:
        import traceback
        traceback.print_exc()
    click.echo(f"refsync: error: {message}", err=True)
    sys.exit(code)


if __name__ == "__main__":
    main()
