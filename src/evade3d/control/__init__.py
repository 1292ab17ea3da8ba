"""The reactive controller: limits, Lemma 1, candidate search, goal seeking."""
