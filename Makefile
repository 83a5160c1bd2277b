# nemablend: `make demo` and `make test` do their own set-up (scripts/setup) on Debian 12 or 13.
# One venv per Debian release (the checkout may be shared with a Debian 13 chroot).
VENV    := .venv/$(shell . /etc/os-release && echo $$VERSION_CODENAME)
PY      := $(VENV)/bin/python
NP      ?= 2
# Open MPI refuses to run as root unless told; 2 cores here, so oversubscribe beyond them.
MPIRUN  := mpirun -n $(NP) $(if $(filter 0,$(shell id -u)),--allow-run-as-root) --oversubscribe
PYTEST  := $(PY) -m pytest
DEMO_OUT ?= results/sphere_ribbon_2d

.PHONY: setup test test-serial test-mpi test-slow demo doctor clean

setup:
	@VENV=$(VENV) bash scripts/setup

## test: serial suite, then the `mpi`-marked subset under mpirun -n 2 (slow tests excluded)
test: setup
	$(PYTEST) -m "not slow" tests
	$(MPIRUN) $(PYTEST) --color=no -m "mpi and not slow" tests

test-serial: setup
	$(PYTEST) -m "not slow" tests

test-mpi: setup
	$(MPIRUN) $(PYTEST) --color=no -m "mpi and not slow" tests

test-slow: setup
	$(PYTEST) -m "slow" tests

## demo: the main demo (the sphere ribbon, 2D blended theory) under mpirun -n 2
demo: setup
	$(MPIRUN) $(PY) demos/sphere_ribbon_2d.py --out $(DEMO_OUT)
	@echo "demo: results in $(DEMO_OUT)/ — summary.json, midsurface.csv, ParaView fields (*.xdmf), PNG figure(s):"
	@ls $(DEMO_OUT)/*.png

doctor: setup
	$(VENV)/bin/nemablend doctor

clean:
	rm -rf .venv results .cache
