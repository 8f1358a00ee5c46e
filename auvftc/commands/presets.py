"""`auvftc presets`: the configuration presets shipped with the package (``--config NAME``)."""

from __future__ import annotations

import argparse
import json

from auvftc import config


def add_arguments(p: argparse.ArgumentParser) -> None:
    """No options of its own."""


def main(args: argparse.Namespace) -> int:
    names = config.presets()
    root = config.preset_dir()
    if args.json:
        print(json.dumps({"directory": str(root), "presets": names}))
    else:
        for name in names:
            print(name)
    return 0
