# Lint, format and type checks of the Python code (settings in pyproject.toml).
## test-lint   ruff: lint and format check of host/, tests/ and tools/ (a few seconds)
## typecheck   mypy on the host package (about 25 s of CPU from a cold cache, 1 s after)
TEST_SUITES += test-lint typecheck
.PHONY: test-lint typecheck
test-lint: setup
	$(VENV)/bin/ruff check host tests tools
	$(VENV)/bin/ruff format --check host tests tools
typecheck: setup
	$(VENV)/bin/mypy
