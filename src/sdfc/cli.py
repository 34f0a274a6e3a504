"""`sdfc`: the project's command-line front door (set-up installs it into the venv).

Each subcommand is a thin layer over the core library; `sdfc <cmd> --help` explains each.
"""
from __future__ import annotations

import argparse
import sys


def _cmd_tables(args) -> int:
    """Print Table 5 as the model computes it from the URDF (eq. 7, 8) beside the printed one."""
    from sdfc import description, model, urdf

    chain = urdf.load_chain(description.urdf_path())
    maxima = model.table5_maxima(chain, description.load_work_ranges())
    printed = description.load_table5()
    print("Table 5 from the URDF (eq. 7, 8 over Table 8's work ranges) vs the paper")
    print(f"{'joint':5} {'M_k max':>9} {'paper':>8} {'dev %':>7} {'G_k max':>9} {'paper':>8} {'dev %':>7}")
    for j in description.JOINTS:
        m, g = maxima[j]["M_k_max"], maxima[j]["G_k_max"]
        pm, pg = printed[j]["M_k_max"], printed[j]["G_k_max"]
        dm = f"{100 * (m - pm) / pm:+7.2f}" if pm else "      -"
        dg = f"{100 * (g - pg) / pg:+7.2f}" if pg else "      -"
        print(f"{j:5} {m:9.4f} {pm:8.4f} {dm} {g:9.4f} {pg:8.4f} {dg}")
    return 0


def _cmd_bench(args) -> int:
    import importlib

    mod = importlib.import_module(f"sdfc.benchmarks.{args.what}")
    return int(mod.main(args.rest) or 0)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sdfc", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True, metavar="COMMAND")

    s = sub.add_parser("tables", help="print Table 5 (M_k, G_k maxima) computed from the URDF")
    s.set_defaults(fn=_cmd_tables)

    s = sub.add_parser("bench", help="benchmarks that print cost figures (plant, firmware, ...)")
    s.add_argument("what", choices=["plant", "firmware", "closed_loop"], help="which benchmark")
    s.add_argument("rest", nargs=argparse.REMAINDER, help="arguments passed to the benchmark")
    s.set_defaults(fn=_cmd_bench)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.fn(args)


if __name__ == "__main__":
    sys.exit(main())
