"""Everything that moves wire-v1 messages: JSON messages and key expressions (:mod:`.messages`),
MCAP recordings (:mod:`.mcap_io`), offline replay (:mod:`.replay`), the Zenoh daemon and the
Rerun dashboards. The estimator itself (:mod:`adaptnav.engine`) does no I/O."""
