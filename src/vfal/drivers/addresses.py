"""The one host-address type of every driver's config: an IP address literal.

No name lookups: a driver sends only to the address it is given, so a cell file names its
robot, sensor and camera by address (``cell.addresses()`` lists every one a session may use).
"""

from __future__ import annotations

import ipaddress
from typing import Annotated

from pydantic import AfterValidator


def ip_literal(host: str) -> str:
    """``host`` as a canonical IP address literal; ValueError (naming it) otherwise."""
    try:
        return str(ipaddress.ip_address(host))
    except ValueError as e:
        raise ValueError(
            f"{host!r} is not an IP address literal (no name lookups: a driver sends only to "
            "the address it is given)"
        ) from e


IPLiteral = Annotated[str, AfterValidator(ip_literal)]
"""A pydantic field type: a string that must be an IP address literal (canonicalised)."""
