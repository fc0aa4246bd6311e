"""The one range of a seed.

Every seed psychoclick takes (``run --seed``, a protocol's ``seed:``, session.json,
``replicate``/``power``/``calibrate --seed``, a trial's device seed) lies in
[0, SEED_LIMIT): numpy's SeedSequence takes any integer >= 0, and below 2^63 every reader
holding int64 (pandas, Arrow, R's bit64) keeps a seed exact. No imports: the protocol
schema, the command line and session.json's checks share it at no cost.
"""

SEED_LIMIT = 2**63
SEED_RULE = "an integer in [0, 2**63)"
