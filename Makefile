# tetherdrag: quick start `make demo`, `make test`. Everything runs in .venv, created if missing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint format validate bench figures docs clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/tetherdrag evaluate cases/note-worked-example.toml cases/crosswind-main-tether.toml

# The whole suite with doctests on two workers (pytest-xdist), then the coverage gate of
# tests/coverage_gate.py: every module of physics, io and studies above 90 % of lines, together
# above 95 %.
test: $(STAMP)
	$(BIN)/python -m pytest -n 2 --cov=tetherdrag_cli --cov-report=
	$(BIN)/python tests/coverage_gate.py

# Every shipped case: built-in checks and [validate] tolerances; JUnit report under out/ (git-ignored).
validate: $(STAMP)
	$(BIN)/tetherdrag validate cases/ --junit out/validate.xml

# Speed figures of docs/performance.md, each a ratio against baselines measured in the same run.
bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[bench]' || echo "casadi not installed: its baselines are skipped"
	# byte-compiled as pip compiles an installed package (an editable install with
	# PYTHONDONTWRITEBYTECODE set would compile the package again in every process)
	$(BIN)/python -m compileall -q tetherdrag_cli
	$(BIN)/python benchmarks/bench.py

lint: $(STAMP)
	$(BIN)/ruff check tetherdrag_cli tests benchmarks docs/*.py
	$(BIN)/ruff format --check tetherdrag_cli tests benchmarks docs/*.py
	$(BIN)/mypy tetherdrag_cli
	$(BIN)/lint-imports

format: $(STAMP)
	$(BIN)/ruff format tetherdrag_cli tests benchmarks docs/*.py
	$(BIN)/ruff check --fix tetherdrag_cli tests benchmarks docs/*.py

# The README's convergence figure: the main tether swept to 65536 elements, so that it shows
# the order-2 fit and, beyond about 4096 elements, the smoothing bias of epsilon taking over;
# and the ground case of docs/convergence.md at full and at a journal's column width.
figures: $(STAMP)
	mkdir -p docs/figures
	$(BIN)/tetherdrag convergence cases/crosswind-main-tether.toml --sweep 1..65536 --plot docs/figures/convergence.png
	$(BIN)/tetherdrag convergence cases/ground-power-main-tether.toml -t 1e-2,1e-4,1e-7 --plot docs/figures/convergence-ground.png
	$(BIN)/tetherdrag convergence cases/ground-power-main-tether.toml -t 1e-2,1e-4,1e-7 --plot-width 3.5 --plot docs/figures/convergence-ground-column.png
	$(BIN)/python docs/make_figures.py
	$(BIN)/tetherdrag convergence cases/crosswind-main-tether.toml -q midpoint,trapezoid,gauss,graded -t 1e-3,1e-5,1e-7 --plot docs/figures/quadratures.png > /dev/null
	$(BIN)/tetherdrag trajectory tests/data/awebox-single-kite.csv --case cases/awebox-single-kite.toml --plot-dir out/trajectory > /dev/null
	cp out/trajectory/segment-10-errors.png docs/figures/trajectory-errors.png
	$(BIN)/tetherdrag shape cases/flexible-main-tether.toml --tension 500..10000 --points 9 -t 1e-2,1e-3 --plot docs/figures/shape.png > /dev/null
	$(BIN)/tetherdrag shape cases/flexible-main-tether.toml --tension 500..10000 --points 9 -t 1e-2,1e-3 --plot-width 3.5 --plot docs/figures/shape-column.png > /dev/null
	mkdir -p out/trajectory-flexible
	(cat cases/awebox-single-kite.toml; printf '\n[tether]\ndensity = 970.0\ntension = 1000.0\n') > out/trajectory-flexible/template.toml
	$(BIN)/tetherdrag trajectory tests/data/awebox-single-kite.csv --case out/trajectory-flexible/template.toml --plot-dir out/trajectory-flexible > /dev/null
	cp out/trajectory-flexible/segment-10-flexible.png docs/figures/trajectory-flexible.png

# docs/cli.md from the commands' help (a test fails when it is stale) and docs/tutorial.md with
# the real output of every command it shows.
docs: $(STAMP)
	$(BIN)/python -m tetherdrag_cli.commands.clidoc > docs/cli.md
	$(BIN)/python docs/make_tutorial.py

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache *.egg-info
