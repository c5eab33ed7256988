# datas: two commands set everything up on a fresh machine with Python 3.11+.
#   make demo   the main job on the bundled fixture flight (report in out/demo/)
#   make test   the test suite
# Both create .venv and install the package with its extras first.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: all venv browser demo test fuzz bench blind blind-foreign foreign lint format clean

all: test

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "datas needs Python 3.11 or newer; set PYTHON=python3.11")'
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[all]'
	@touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/datas demo --out out/demo

# Debian's Chromium, for the test that opens the analysis report in a real browser. Installed
# where this is a Debian machine and we are root; otherwise that one test skips and says why.
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "installing Debian's chromium for the report browser test"; \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
	      || echo "chromium could not be installed: the report browser test will skip"; \
	  else echo "no chromium (Debian package chromium): the report browser test will skip"; fi; }

test: $(STAMP) browser
	$(BIN)/python -m pytest

# The fuzzers (tests/fuzz: NovAtel framing, SY016 lines, flight-file reader) with a long
# budget: FUZZ_SCALE times CI's examples (about 30 s there), random rather than CI's fixed
# ones, failures kept in .hypothesis/ and tried first next time. FUZZ_SCALE=500 make fuzz.
FUZZ_SCALE ?= 50
fuzz: $(STAMP)
	HYPOTHESIS_PROFILE=fuzz FUZZ_SCALE=$(FUZZ_SCALE) $(BIN)/python -m pytest tests/fuzz -q

bench: $(STAMP)
	$(BIN)/python -m bench

# The blind harness of the diagnosis (about an hour; not part of make test). Segments of
# BLIND_MINUTES: 7.5 keeps it within the hour (52 min at 8b17e16; 5 min: 37 min); 10, the
# page's flights, took 104 min at 1f1beff, before the simulator was 1.5-1.7 times faster.
BLIND_MINUTES ?= 7.5
blind: $(STAMP)
	$(BIN)/python -m bench.blind --minutes $(BLIND_MINUTES) --out out/blind

# The same harness on flights written by another program: bench.pageflight, an independent
# implementation of the baseline page that imports nothing from datas (BLIND_CASES of them).
BLIND_CASES ?= 22
blind-foreign: $(STAMP)
	$(BIN)/python -m bench.blind --generator pageflight --cases $(BLIND_CASES) \
		--minutes $(BLIND_MINUTES) --out out/blind-foreign

# Named cases on bench.pageflight's flights (two baselines, five effects), diagnosed --quick.
foreign: $(STAMP)
	$(BIN)/python -m bench.foreign --quick --out out/foreign

lint: $(STAMP)
	$(BIN)/ruff check datas tests bench fixtures
	$(BIN)/ruff format --check datas tests bench fixtures

format: $(STAMP)
	$(BIN)/ruff format datas tests bench fixtures

clean:
	rm -rf $(VENV) out build *.egg-info .pytest_cache .ruff_cache
