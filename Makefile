# The two commands the README opens with:
#   make demo   - the main job (set-up on first use, then tune/experiments/report)
#   make test   - the whole test suite (set-up on first use)
SHELL := /bin/bash
.PHONY: demo test setup bench clean

setup:
	@bash tools/setup.sh

demo: setup
	@source env.sh && sdfc demo $(ARGS)

test: setup
	@source env.sh && bash tools/run_tests.sh $(ARGS)

bench: setup
	@source env.sh && sdfc bench $(ARGS)

clean:
	rm -rf build install log .venv env.sh src/sdfc/plant/_compiled
