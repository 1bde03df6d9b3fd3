"""ament_flake8's line limit: every Python line of the project within 99 columns."""
from pathlib import Path

import pytest

#: ament_flake8's max-line-length (ament_lint's configuration for ROS 2 Python packages).
MAX_COLUMNS = 99
#: The project's own Python: the packages, their tests, the benchmarks and tools.
SOURCE_FOLDERS = ("src", "test", "bench", "tools")


def _python_files(repo: Path) -> list[Path]:
    return sorted(path for folder in SOURCE_FOLDERS for path in (repo / folder).rglob("*.py")
                  if "__pycache__" not in path.parts)


def test_there_is_python_to_check(repo):
    assert len(_python_files(repo)) > 100


@pytest.mark.parametrize("folder", SOURCE_FOLDERS)
def test_every_line_fits_in_99_columns(repo, folder):
    too_long = [f"{path.relative_to(repo)}:{number}: {len(line)} columns"
                for path in _python_files(repo) if path.parts[len(repo.parts)] == folder
                for number, line in enumerate(path.read_text().splitlines(), start=1)
                if len(line) > MAX_COLUMNS]
    assert not too_long, "\n".join(too_long)
