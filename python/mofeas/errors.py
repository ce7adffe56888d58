# SPDX-License-Identifier: Apache-2.0
"""The error classes of mofeas, in one place (pure Python: importable without the compiled extension).

Every error mofeas raises on purpose derives from :class:`MofeasError`, and keeps the standard class users catch
(``ValueError`` for bad values and files, ``OSError`` for output that cannot be written) as a second base. The C++
core's exceptions arrive as subclasses of these: ``mofeas::FileError`` as :class:`FileFormatError`,
``mofeas::InvalidInput`` as :class:`InvalidInputError`, any other ``mofeas::Error`` as :class:`CoreError`.
"""

from __future__ import annotations


class MofeasError(Exception):
    """Base of every mofeas error."""


class CoreError(MofeasError, RuntimeError):
    """An error of the C++ core that is neither a file nor an input error."""


class FileFormatError(MofeasError, ValueError):
    """A missing, unreadable, foreign or malformed file; the message names the file, field and value."""


class InvalidInputError(MofeasError, ValueError):
    """A value out of its range or shape; the message names the field and value."""


class OutputError(MofeasError, OSError):
    """An output that cannot be written (an existing file in the way, a full disk, no permission)."""
