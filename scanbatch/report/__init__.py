"""Views of a run: text.py (the summary as text and JSON), page.py (``--report``: the run as one page)."""
