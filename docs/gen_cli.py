"""Write docs/cli.md from the CLI's own argument parser (``dqnlib.cli.build_parser``).

python docs/gen_cli.py          # rewrite docs/cli.md
python docs/gen_cli.py --check  # exit 1 if docs/cli.md is out of date

tests/test_docs_recipes.py checks that the committed page matches the parser.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from dqnlib.cli import build_parser

PAGE = Path(__file__).resolve().parent / "cli.md"
WIDTH = "100"  # argparse wraps help text to $COLUMNS; fixed so the page does not depend on it

INTRO = """# CLI reference

`dqnlib` (also `python -m dqnlib`) has four commands. This page is generated from the
parser itself by `python docs/gen_cli.py`; a test fails when it is out of date.

The configuration of `dqnlib train` is built in layers: the defaults of
[`Config`](api/config.md), then the preset (`dqnlib presets CartPole-v1` lists them,
`--show NAME` prints one resolved), then `--seed` and `--steps`, then every
`--set key=value` in order. Keys are the dotted field names of `Config`, for example
`agent.lr`, `replay.sampler`, `replay.partitions`, `exploration.random_episode_every`,
`early_stop.threshold`; a value is read as JSON when it parses (`true`, `5e-4`,
`[64,64]`, `null`) and as a string otherwise. An unknown key or a bad value exits with
code 2 and a message naming the key.
"""


def render() -> str:
    """The page's markdown: the intro, then ``--help`` of the program and each command."""
    previous = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = WIDTH
    try:
        parser = build_parser()
        sections = [INTRO, "## dqnlib\n", _block(parser.format_help())]
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        for name, command in sub.choices.items():
            sections += [f"## dqnlib {name}\n", _block(command.format_help())]
    finally:
        if previous is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = previous
    return "\n".join(sections)


def _block(text: str) -> str:
    return f"```text\n{text.rstrip()}\n```\n"


def main() -> int:
    page = render()
    if "--check" in sys.argv[1:]:
        if PAGE.read_text() != page:
            print(f"{PAGE} is out of date: run python docs/gen_cli.py", file=sys.stderr)
            return 1
        return 0
    PAGE.write_text(page)
    print(f"wrote {PAGE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
