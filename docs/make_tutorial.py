"""Write docs/tutorial.md: the tutorial's prose with the real output of every command in it;
check the session of docs/api.md and write its figure.

Run from the repository root (``make docs`` does): ``.venv/bin/python docs/make_tutorial.py``.
Each command runs with ``TETHERDRAG_PLAIN=1`` (no colour, 120 columns), as a user's would in a
pipe; files it writes go under ``out/tutorial/`` (git-ignored).
"""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent

STEPS: list[tuple[str, str | None]] = [
    (
        """# Tutorial: from a case file to a convergence plot and a CI job

Every command below was run from the repository root after `make demo`, and its output is shown
as it came out (regenerate this page with `make docs`; timings will differ). The commands are
those of `.venv/bin/`; `source .venv/bin/activate` puts them on your `PATH`.

## 1. The note's worked example

The note *Tether drag in the awebox* explains why one element underestimates the drag with a
thought experiment: the apparent speed grows linearly from 0 to 8 m/s along the segment. One
element gives 16, two give 20, four give 21, and the integral is 64/3 = 21.33 (in units of
`C_D (rho/2) d L`). `cases/note-worked-example.toml` is that case:""",
        "cat cases/note-worked-example.toml",
    ),
    (
        "`evaluate` prints every model next to the reference, with its error:",
        "tetherdrag evaluate cases/note-worked-example.toml",
    ),
    (
        """The table reads by quantity: total drag, the force at each node, the moment about the
segment midpoint. 'split' and 'single' agree (one element has no moment arm), 'multi' with 4
elements gives 21, and the reference is the integral to 1e-16. The errors are normalised by the
reference drag (and by `|D_ref| L` for the moment), so they can be compared across quantities.
The two warnings are right: a thought experiment in units chosen for round numbers has a 1 m
tether in air of 2 kg/m^3. Valid but implausible input is always computed as given and said on
stderr (and in the JSON `warnings`); `--strict` turns it into exit code 2
([case-format.md](case-format.md#warnings)).

A misspelt key is answered with what was probably meant, in one line, exit code 2:""",
        "tetherdrag evaluate tests/data/misspelt.toml",
    ),
    (
        """## 2. A real case

`cases/crosswind-main-tether.toml` is an instant of a power cycle optimised by the awebox
toolbox: the kite at 46 m/s on a 156 m tether in a log wind. The same command, with 20 elements
instead of the case's 5 (`--json` prints the same numbers as JSON, for scripts):""",
        "tetherdrag evaluate cases/crosswind-main-tether.toml --elements 20",
    ),
    (
        """## 3. How many elements?

`convergence` sweeps N_E from 1 to 1024, fits the observed order over the range where the
errors follow one power law, predicts the order from the case, and answers "how many elements
for this tolerance" with the smallest N_E whose error is below it (evaluated between and, if
need be, beyond the sweep points):""",
        "tetherdrag convergence cases/crosswind-main-tether.toml --plot out/tutorial/convergence.png",
    ),
    (
        """The figure it wrote (here the one of `make figures`, swept further, to 65536 elements, where
the smoothing bias of `epsilon` takes over):

![convergence](figures/convergence.png)

A power-law wind from the ground is less forgiving: the drag density behaves like
`z^(2 alpha)` at the anchor, and the error is `C1 N^-2 + C2 N^-(1 + 2 alpha)`
([convergence.md](convergence.md#the-predicted-order)). Asked for 1 % at the kite node
(`--quantity upper`) and for 1e-7:""",
        "tetherdrag convergence cases/ground-power-main-tether.toml -t 1e-2 -t 1e-7 --quantity upper",
    ),
    (
        """The local slopes drift from 2 towards the predicted 1.28; the answer for 1e-7 lies beyond
the sweep, is predicted by the error model with those two terms, and then evaluated.

## 4. Do the node forces reproduce the drag?

`check` applies every split rule to the same element drags and recomputes force, moment, axial
share and power from the node positions and velocities, never through the rule itself:""",
        "tetherdrag check cases/crosswind-main-tether.toml",
    ),
    (
        """The note's printed eq. (14) (`document`) fails the moment, and so does awebox's
'equivalent' model as it is coded (`awebox-equivalent`, the moment along one frame axis
reversed); the corrected split and awebox's lever rule pass ([checks.md](checks.md)). The exit code is 0 when the case's own rule passes.

## 5. A CI job

`validate` runs the built-in checks and each case's `[validate]` tolerances over a folder, and
writes JUnit XML that CI systems display:""",
        "tetherdrag validate cases/ --junit out/tutorial/report.xml",
    ),
    (
        """In a CI configuration this is one line, for example in GitHub Actions:

```yaml
- run: pip install . && tetherdrag validate my-cases/ --strict --junit out/report.xml
```

It exits 1 when a model leaves its tolerance and 2 when a case file is bad (with the file and
key named), and with `--strict` also 2 when a case warned (the worked example above would). The
summary notes the cases without a `[validate]` table, which ran only the built-in checks.

## 6. A whole orbit

`trajectory` reads an awebox export (`trial.write_to_csv`), evaluates every segment at every
instant, audits every one of awebox's own tether-drag models the export holds, and answers which
N_E the orbit needs. The template case supplies wind, air and drag (awebox does not export them):""",
        "tetherdrag trajectory tests/data/awebox-single-kite.csv --case cases/awebox-single-kite.toml "
        "--sweep 1..32 --plot-dir out/tutorial/fig",
    ),
    (
        """The last table is the audit: the tool reproduces each of awebox's six exported models from
the states to about 1e-12 of the drag, so the export holds what their formulas say; `homotopy`
equals `multi`, the model in use. Judged from first principles, `multi` keeps the force and
moment of its own 5 elements, while `equivalent` misses their moment by half of `|D| L`, and
`trivial` and `kite_only` are about as far from the truth (27 % and 31 % in force) as one
element, `split` ([checks.md](checks.md#auditing-an-awebox-export)). The run's N_E = 5 leaves 1.6 % at the kite
node; 0.1 % would need 21 elements. The figures: node forces, errors and drag power over the
cycle, and the orbit coloured by the error of 'multi':

![errors](figures/trajectory-errors.png)

## 7. Is the straight segment right?

Every model above, and the reference, puts the segment on its straight chord. A real tether
sags under its weight and bellies under its own drag, and at low tension the shape, not N_E,
sets the error. `cases/flexible-main-tether.toml` is a 300 m main tether from the ground station
to a kite flying crosswind at 40 m/s, with a `[tether]` table: Dyneema, 5 mm, 970 kg/m^3, pulled
by the kite with 3 kN ([case-format.md](case-format.md)). `shape` solves the quasi-static shape
of the flexible tether between the two nodes under the same drag, its weight and the centrifugal
load, and compares its node forces with the straight segment's under the same loads, in the
parts normal to the chord (along the chord the straight model carries a free tension;
[theory.md](theory.md#the-flexible-tether)):""",
        "tetherdrag shape cases/flexible-main-tether.toml",
    ),
    (
        """The first line is the answer: at 3 kN the straight segment is 0.59 % of |D| off at the
kite (sag 6.1 m). On reel-in or in light wind the tension is lower; at 800 N it is 2.4 %:""",
        "tetherdrag shape cases/flexible-main-tether.toml --tension 800",
    ),
    (
        """Where does the straight segment stop being good enough? A sweep of the tension, with the
tension below which the error exceeds each tolerance, located to 1 % in tension:""",
        "tetherdrag shape cases/flexible-main-tether.toml --tension 500..10000 --points 9 -t 1e-2,1e-3 "
        "--plot out/tutorial/shape.png",
    ),
    (
        """Below about 480 N no shape holds at all (the drag grows as the tether bellies): such a tension
is said, never printed as a result. The figure: the shape in the chord's plane beside the chord,
the normal parts of both force pairs, and the error against the tension with the answers:

![shape](figures/shape.png)

The straight-segment error is a floor under every straight model. `convergence` draws it and
says when a tolerance lies below it:""",
        "tetherdrag convergence cases/flexible-main-tether.toml --quantity upper --sweep 1..64 -t 1e-2,1e-4",
    ),
    (
        """1e-4 needs 59 elements against the straight reference, but the straight segment itself is
0.59 % off the flexible tether at the kite: past N_E = 8 refining buys nothing at 3 kN. A whole
orbit: `out/tutorial/awebox-flexible.toml` is `cases/awebox-single-kite.toml` with a
`[tether]` table (awebox's density; `trajectory` takes the tension at every instant from the
export's multiplier, `z_lambda10 |q_u - q_l|`, awebox's own `tether_force10`):""",
        "tail -n 4 out/tutorial/awebox-flexible.toml",
    ),
    (
        None,
        "tetherdrag trajectory tests/data/awebox-single-kite.csv --case out/tutorial/awebox-flexible.toml "
        "--plot-dir out/tutorial/fig-flexible",
    ),
    (
        """Through reel-out the straight segment stays within 8.4e-4 of the flexible tether; in reel-in
the tension falls to 890 N, the tether sags 3.8 m, and the straight segment is 1.5 % off at the
kite (t = 5.98 s), about what 'multi' with the run's N_E = 5 leaves against the straight
reference (1.6 %): there refining N_E buys nothing.

![flexible](figures/trajectory-flexible.png)

## 8. Millions of states

`batch` streams states from HDF5 through the same kernels. `--example` writes a synthetic
crosswind orbit to try it on:""",
        "tetherdrag batch --example out/tutorial/states.h5 --states 100000",
    ),
    (
        None,
        "tetherdrag batch out/tutorial/states.h5 --case cases/crosswind-main-tether.toml --out out/tutorial/results.h5",
    ),
    (
        """The layout of both files is in [hdf5-format.md](hdf5-format.md); speed figures in
[performance.md](performance.md).

## 9. Drag coefficients

`cd` prints (and plots) the drag-coefficient correlations a case can use with
`[drag] model = "reynolds"`:""",
        "tetherdrag cd --plot out/tutorial/cd.png",
    ),
    (
        """![cd](figures/cd.png)

## 10. From Python

The commands are thin layers over the package's functions:""",
        "python -c \"import tetherdrag_cli as td; case = td.load_case('cases/note-worked-example.toml'); "
        "ev = td.evaluate_case(case, elements=2); print(ev.models['multi'].forces.total[0], ev.reference_forces.total[0])\"",
    ),
    ("That is the note's 20 against 64/3.", None),
]


#: Commands shown for their error (exit code 2).
EXIT_2 = {"tetherdrag evaluate tests/data/misspelt.toml"}


def run(command: str) -> str:
    env = dict(os.environ, TETHERDRAG_PLAIN="1", PATH=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}")
    proc = subprocess.run(
        shlex.split(command), cwd=ROOT, env=env, capture_output=True, text=True, check=False
    )
    if proc.returncode not in (0, 1) and command not in EXIT_2:
        raise SystemExit(f"{command}: exit {proc.returncode}\n{proc.stderr}")
    text = proc.stdout + (proc.stderr if proc.stderr.strip() else "")
    return "\n".join(line.rstrip() for line in text.rstrip().splitlines())


#: The template of section 7's orbit: the shipped one with a [tether] table.
FLEXIBLE_TEMPLATE = """
[tether]
density = 970.0     # kg/m^3, awebox's params.tether.rho
tension = 1000.0    # N: not used by trajectory (the export's z_lambda10 gives it)
"""


def main() -> None:
    (ROOT / "out" / "tutorial").mkdir(parents=True, exist_ok=True)
    template = (ROOT / "cases" / "awebox-single-kite.toml").read_text() + FLEXIBLE_TEMPLATE
    (ROOT / "out" / "tutorial" / "awebox-flexible.toml").write_text(template)
    parts = []
    for prose, command in STEPS:
        if prose:
            parts.append(prose)
        if command:
            parts.append(f"```\n$ {command}\n{run(command)}\n```")
    (ROOT / "docs" / "tutorial.md").write_text("\n\n".join(parts) + "\n")
    api_page()


def api_page() -> None:
    """Run the session of docs/api.md as a doctest (its outputs are real) and keep its figure."""
    import doctest
    import shutil

    (ROOT / "out" / "api").mkdir(parents=True, exist_ok=True)
    os.chdir(ROOT)
    flags = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
    failed, _ = doctest.testfile(str(ROOT / "docs" / "api.md"), module_relative=False, optionflags=flags)
    if failed:
        raise SystemExit("docs/api.md: the session's outputs are stale (see above)")
    shutil.copyfile(
        ROOT / "out" / "api" / "convergence.png", ROOT / "docs" / "figures" / "api-convergence.png"
    )


if __name__ == "__main__":
    main()
