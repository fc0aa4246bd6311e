"""Exports of verified sessions for other tools: a BIDS dataset (:mod:`.bids`, with the
traces as physio files, :mod:`.physio`) or PsychoPy-shaped CSVs (:mod:`.psychopy`).

Every export reads the session through :mod:`.source` (refused unless it verifies), writes
into a staging directory next to ``--out`` and renames it once complete (:mod:`.target`), so
an interrupted export leaves no half-written dataset under the name asked for. The column
texts (descriptions, units) come from :mod:`psychoclick.record.format`, never a copy.
"""
