# pneu-servo: every target does its own set-up (scripts/setup.sh is idempotent and fast when warm).
.PHONY: setup test test-unit test-system test-stress demo evaluate bench clean

setup:
	@bash scripts/setup.sh

test: setup
	@bash scripts/run.sh pytest $(ARGS)

test-unit: setup
	@bash scripts/run.sh pytest-unit

test-system: setup
	@bash scripts/run.sh pytest-system

# the whole suite 3 times in a row, one busy-loop process per core beside it (about 15 min)
test-stress: setup
	@bash scripts/run.sh pytest-stress $(ARGS)

demo: setup
	@bash scripts/run.sh demo $(ARGS)

# the evaluation report with the full budgets into out/evaluation (about 21 min on 2 cores at load 2-3)
evaluate: setup
	@bash scripts/run.sh evaluate $(ARGS)

bench: setup
	@bash scripts/run.sh bench $(ARGS)

clean:
	rm -rf build install log .pytest_cache
