"""The record of a session as files: confined, untrusted-input file access
(:mod:`~psychoclick.record.files`), the hash chain over trials.csv
(:mod:`~psychoclick.record.chain`), the data format (:mod:`~psychoclick.record.format`), the
one parser of trials.csv (:mod:`~psychoclick.record.trials`) and the one reader of a
protocol.yaml's facts (:mod:`~psychoclick.record.protocol`). The base layer: nothing here
imports psychoclick above it (errors, names, components, the YAML reader and the adaptive
procedures are base modules too), so analysis/ and the session store read the same record
the same way."""
