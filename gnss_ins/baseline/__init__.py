"""The classic complementary-filter / dead-reckoning pipeline every smoother result is
compared with: filters and yaw, forward velocity, car dynamics (ω·Ẋ, x_c, mounting yaw),
GPS handling, dead reckoning, the whole run (:mod:`.core`) and the run folder
(:mod:`.run`, :mod:`.report`). Configured by :mod:`.config` (``configs/baseline.toml``)."""
