"""The seed paper made executable: symbolic model, Section 3 properties, nilpotent approximation.

Requires the ``analysis`` extra (sympy). Every function derives its result from the
project's own code; nothing is copied from the paper except where a function is
explicitly named ``paper_*`` (the printed expressions, kept for comparison).
"""
