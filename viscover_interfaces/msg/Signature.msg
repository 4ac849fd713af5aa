# A signature of viscover's team traffic, after MAVLink 2's message signing (docs/design.md,
# "Signed team traffic"): the sender's secret key (its robot's, derived from the team's), a
# timestamp that never repeats and only grows per sender and stream (a replay is refused), and
# HMAC-SHA-256 over the message's CDR bytes with this field zeroed (a service answer: and the
# request's mac, so that an answer fits its request only). All zero: not signed.
uint64 timestamp                          # [10 us] since 2015-01-01 00:00 UTC (MAVLink 2's unit)
uint8[32] mac                             # HMAC-SHA-256
