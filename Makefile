# The two commands of the README, and a few more. Each target installs what is missing first.
.PHONY: setup demo test lint format proto

setup:
	@bash scripts/setup.sh

demo: setup
	.venv/bin/fruitmap demo

test: setup
	bash scripts/check.sh

lint: setup
	.venv/bin/ruff check . && .venv/bin/ruff format --check .

format: setup
	.venv/bin/ruff check --fix . && .venv/bin/ruff format .

proto: setup
	scripts/gen_proto.sh
