"""What the readers of the user's text files (scenarios, start states, demonstrations, plans) say of one
that is not UTF-8: the same words and the byte at fault, whichever file it is."""

from __future__ import annotations


def not_utf8(e: UnicodeDecodeError) -> str:
    """``not UTF-8 text (byte 0x.. at offset N)``: the start of the message for a file that failed to decode."""
    return f"not UTF-8 text (byte 0x{e.object[e.start]:02x} at offset {e.start})"
