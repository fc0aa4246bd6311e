"""The record of a session as files: confined, untrusted-input file access
(:mod:`~psychoclick.record.files`) and the hash chain over trials.csv
(:mod:`~psychoclick.record.chain`). The base layer: nothing here imports the rest of
psychoclick, so analysis/ and the session store read the same record the same way."""
