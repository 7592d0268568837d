"""Teach-and-improvise planning: the problem description (``problem``) kept apart from the search (``search``)."""
