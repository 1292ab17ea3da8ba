from hypothesis import HealthCheck, settings

# CI: a fixed, derandomized profile with a bounded number of examples.
settings.register_profile(
    "ci",
    derandomize=True,
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("ci")
