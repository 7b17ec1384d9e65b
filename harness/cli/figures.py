"""``harness force-networks``: pictures of where the inferred forces are wrong (results/force_networks/)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import UserError
from ..paths import REPO
from .flags import real, whole


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "force-networks", help="draw each base packing's force network coloured by the inferred-force error",
        description="Infer the forces of each dataset (method 3, default settings) under the paper's stress noise "
                    "and draw its 3D force network, each contact coloured by ||f| - |f_GT|| / <|f_GT|> and as "
                    "wide as its true force; writes NAME.png per dataset and provenance.json.")
    p.add_argument("datasets", nargs="*", metavar="DATASET",
                   help="shipped dataset names (default: the six base packings, uniaxial and triaxial at "
                        "0.1, 0.5 and 1 MPa, E = 1 GPa)")
    p.add_argument("--out", type=Path, default=REPO / "results" / "force_networks", metavar="DIR",
                   help="output folder (default results/force_networks)")
    p.add_argument("--stress-noise", type=real(0), default=1.0, metavar="SCALE",
                   help="the paper's stress noise (E*1e-4 diag, E*5e-5 off-diag) x SCALE (default 1)")
    p.add_argument("--seed", type=whole(0), default=0, help="seed of the noise generator (default 0)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..report.force_networks import BASE_PACKINGS, write_force_networks

    if args.stress_noise < 0:
        raise UserError("--stress-noise must be >= 0")
    record = write_force_networks(args.out, datasets=args.datasets or BASE_PACKINGS, noise_scale=args.stress_noise,
                                  seed=args.seed, progress=lambda name: print(f"  {name}", file=sys.stderr))
    for name, s in record["solves"].items():
        print(f"{name}: f_e {s['f_e']:.3f}, theta_e {s['theta_e_deg']:.1f} deg ({s['solver']}, {s['status']})")
    print(f"wrote {len(record['files'])} figures and provenance.json to {args.out}")
    return 0
