"""The package metadata's long description: README.md with its relative links made absolute.

README.md links to the docs and files relative to the repository (they work from a clone);
the package index shows the description without the repository beside it, so here every
relative link points at the file on GitHub (images, already absolute, are left as they are).
Everything else is in pyproject.toml.
"""

import re
from pathlib import Path

from setuptools import setup

#: where the repository's files are read on GitHub
BLOB = "https://github.com/wedge-env/wedge-env/blob/main/"
#: a markdown link or image ``[text](target)``
LINK = re.compile(r"(!?\[[^\]]*\]\()([^)\s]+)(\))")


def absolute_links(text: str) -> str:
    """``text`` with every relative link target prefixed with :data:`BLOB` (absolute URLs and
    in-page anchors unchanged)."""

    def sub(m: re.Match) -> str:
        target = m.group(2)
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            return m.group(0)
        return m.group(1) + BLOB + target.removeprefix("./") + m.group(3)

    return LINK.sub(sub, text)


if __name__ == "__main__":
    readme = Path(__file__).with_name("README.md").read_text(encoding="utf-8")
    setup(
        long_description=absolute_links(readme),
        long_description_content_type="text/markdown",
    )
