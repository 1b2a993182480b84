"""``python -m vgrasp``: the Python package's commands.

``python -m vgrasp export-policy policy.json -o policy.onnx`` writes a trained policy as ONNX
(``vgrasp export-policy`` runs the same).
"""

from __future__ import annotations

import argparse
import os
import sys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m vgrasp", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    exp = sub.add_parser(
        "export-policy",
        help="write a policy.json as ONNX (input 'obs' [batch, obs_dim], output 'action' [batch, action_dim])",
    )
    exp.add_argument("policy", help="a policy.json written by vgrasp train (or the bundled assets/policy/sphere.json)")
    exp.add_argument("-o", "--out", required=True, help="the ONNX file to write")
    exp.add_argument("--opset", type=int, default=17, help="ONNX opset (default 17)")
    args = parser.parse_args(argv)

    from vgrasp.policy import PolicyFormatError, export_onnx, read_checkpoint

    try:
        ck = read_checkpoint(args.policy)
        out = export_onnx(ck, args.out, opset=args.opset)
    except PolicyFormatError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except ImportError as e:
        print(f"error: export-policy needs the onnx package ({e}); pip install onnx", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"error: {args.out}: {e.strerror or e}", file=sys.stderr)
        return 1
    size = os.path.getsize(out)
    print(f"wrote {out} ({size / 1024:.0f} KiB): obs [batch, {ck.obs_dim}] -> action [batch, {ck.action_dim}]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
