"""Choosing the profile ``dvc repro`` runs: ``use-profile``, and ``with-profile``, which the make targets use."""

from __future__ import annotations

import argparse
from pathlib import Path

from benchmark.common.errors import ConfigError, UsageError
from benchmark.common.io import atomic_write_text
from benchmark.pipeline import profile_switch
from benchmark.pipeline.commands.common import DEFAULT_PARAMS
from benchmark.pipeline.config import load_params


def cmd_use_profile(args: argparse.Namespace) -> int:
    """Rewrite only the ``profile:`` line, keeping the file's comments and layout."""
    params = load_params(args.params)
    if args.name not in params.profiles:
        raise ConfigError("profile", "unknown profile", got=args.name, allowed=sorted(params.profiles),
                          source=args.params)
    text = Path(args.params).read_text(encoding="utf-8")
    if not profile_switch.PROFILE_LINE.search(text):
        raise ConfigError("profile", "no top-level 'profile: NAME' line to rewrite", source=args.params)
    if params.profile != args.name:
        atomic_write_text(args.params, profile_switch.with_profile(text, args.name))
        print(f"{args.params}: profile {params.profile} -> {args.name}")
    if line := profile_switch.discard(args.params):
        print(line)
    return 0


def cmd_with_profile(args: argparse.Namespace) -> int:
    """Run a command (``dvc repro ...``) with ``profile:`` set to PROFILE, then restore the file's own
    profile, even after a failure, Ctrl-C or SIGTERM: choosing a profile leaves no tracked file changed.
    ``--publish-lock`` copies the run's dvc.lock to ``results/<profile>/dvc.lock`` once it succeeds."""
    import shutil
    import signal
    import subprocess

    command = list(args.command)
    if "--" in command:
        # argparse.REMAINDER keeps the options written between PROFILE and "--" (make replicate writes
        # `with-profile mini --publish-lock -- dvc repro`): read them here.
        cut = command.index("--")
        for option in command[:cut]:
            if option != "--publish-lock":
                raise UsageError(f"with-profile: unknown option {option!r} before --; allowed there: "
                                 "--publish-lock (--params FILE goes before PROFILE)")
            args.publish_lock = True
        command = command[cut + 1:]
    if not command:
        raise UsageError("with-profile: give the command to run after --, e.g. -- dvc repro")
    previous = load_params(args.params).profile
    path = Path(args.params)
    original = path.read_text(encoding="utf-8")

    def stop(signum: int, _frame: object) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    handler = signal.signal(signal.SIGTERM, stop)
    # Journalled first, so that even a kill -9 cannot leave the file switched.
    profile_switch.begin(args.params, original, previous, args.name)
    try:
        cmd_use_profile(argparse.Namespace(params=args.params, name=args.name))
        code = subprocess.run(command, check=False).returncode
        if code == 0 and args.publish_lock:
            target = Path(f"results/{args.name}/dvc.lock")
            shutil.copyfile("dvc.lock", target)
            print(f"{target}: the lock of this run")
        return code
    except KeyboardInterrupt:
        return 130
    finally:
        if path.read_text(encoding="utf-8") != original:
            atomic_write_text(path, original)
            print(f"{args.params}: profile back to {previous}")
        profile_switch.end(args.params)
        signal.signal(signal.SIGTERM, handler)

def register(commands: argparse._SubParsersAction) -> None:
    sub = commands.add_parser("use-profile", help="select the profile that dvc repro runs",
                              description="Set the 'profile:' line of the params file.")
    sub.add_argument("name", help="profile name (smoke, mini, paper, or one you defined)")
    sub.add_argument("--params", default=DEFAULT_PARAMS, help="params file (default: %(default)s)")
    sub.set_defaults(run=cmd_use_profile)

    sub = commands.add_parser(
        "with-profile", help="run a command (dvc repro ...) under a profile, then restore params.yaml",
        description="Select PROFILE in the params file, run the command after --, and put the file's own "
                    "profile back afterwards, whatever happens (the make targets run dvc this way).")
    sub.add_argument("name", help="profile name (smoke, mini, paper, or one you defined)")
    sub.add_argument("--params", default=DEFAULT_PARAMS, help="params file (default: %(default)s)")
    sub.add_argument("--publish-lock", action="store_true",
                     help="after success, copy dvc.lock to results/<profile>/dvc.lock (a published profile's "
                          "lock)")
    sub.add_argument("command", nargs=argparse.REMAINDER, help="-- and the command, e.g. -- dvc repro")
    sub.set_defaults(run=cmd_with_profile)
