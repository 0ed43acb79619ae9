"""wire-v1: the message models, parsing, encoding, key expressions, and the one ingest that offline
replay and the daemon share (:class:`~adaptnav.wire.ingest.Ingest`)."""
