"""The check that a ``--json`` output's "units" object covers its numbers (rimless_jax.results.UNITS)."""


def numeric_keys(x, found=None) -> set:
    """Keys (at any depth) whose values are numbers or (nested) lists holding one; not bools."""
    found = set() if found is None else found

    def is_num(v):
        if isinstance(v, list):
            return any(is_num(w) for w in v)
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    if isinstance(x, dict):
        for k, v in x.items():
            if k == "units":
                continue
            if is_num(v):
                found.add(k)
            numeric_keys(v, found)
    elif isinstance(x, list):
        for v in x:
            numeric_keys(v, found)
    return found


def all_keys(x, found=None) -> set:
    """Every key at any depth (but inside "units")."""
    found = set() if found is None else found
    if isinstance(x, dict):
        for k, v in x.items():
            if k != "units":
                found.add(k)
                all_keys(v, found)
    elif isinstance(x, list):
        for v in x:
            all_keys(v, found)
    return found


def assert_units_cover(out: dict) -> None:
    """Every numeric key of ``out`` has a unit, and only keys that are there have one."""
    keys = numeric_keys(out)
    assert keys and keys <= set(out["units"]), sorted(keys - set(out["units"]))
    assert set(out["units"]) <= all_keys(out)
