"""Seeds for the tests' random inputs that are the same in every process.

``hash`` of a string changes from one interpreter to the next (PYTHONHASHSEED), so a seed made
from it gave every CI run other inputs: a failure could not be rerun.  CRC-32 of the
parameters' text is fixed.
"""

import zlib


def stable_seed(*parts: object) -> int:
    """A 32-bit seed from the test's parameters, equal in every process."""
    return zlib.crc32(repr(parts).encode())
