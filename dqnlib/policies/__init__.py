"""Policies shipped with dqnlib (``shipped``): trained networks with the card that says what
environment they expect, refused when the environment no longer matches."""
