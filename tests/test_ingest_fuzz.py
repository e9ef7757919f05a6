"""Fuzz: random and mutated lines never raise anything but LogError, and every line is accounted for."""

from pathlib import Path

from hypothesis import HealthCheck, given, settings, strategies as st

from usblcal.read.telegrams import LogError, ReaderOptions, ReadSettings, read_log_text

LOGS = Path(__file__).parent / "data" / "logs"
SEEDS = [ln for p in sorted(LOGS.glob("*.log")) for ln in p.read_bytes().split(b"\n") if ln]
LAYOUTS = ["bare", "iso", "navipac", r"regex:^<(?P<time>[^>]*)>\|(?P<sentence>.*)$"]
OPTS = ReaderOptions(psimssb_north_up_axes="x-east", ptsax_frame="raw", ptsax_transceiver_depth=0.0,
                     evologics_axes="rfu")


@st.composite
def mutated(draw):
    line = bytearray(draw(st.sampled_from(SEEDS)))
    for _ in range(draw(st.integers(0, 4))):
        op = draw(st.sampled_from(["replace", "insert", "delete", "truncate"]))
        pos = draw(st.integers(0, max(len(line) - 1, 0)))
        if op == "replace" and line:
            line[pos] = draw(st.integers(0, 255))
        elif op == "insert":
            line[pos:pos] = draw(st.sampled_from([b",", b"*", b"$", b" ", b"-", b".", b"\r", b"9", b"\x00", b"\xff"]))
        elif op == "delete" and line:
            del line[pos]
        elif op == "truncate":
            del line[pos:]
    return bytes(line).replace(b"\n", b"")


lines = st.lists(st.one_of(mutated(), st.binary(max_size=60).map(lambda b: b.replace(b"\n", b"")),
                           st.sampled_from(SEEDS)), min_size=1, max_size=40)


def _account(d) -> None:
    s = d.summary
    assert s.lines == s.blank + s.n_bad + sum(s.records.values())
    for reason, ex in s.examples.items():
        assert 1 <= len(ex) <= min(5, s.bad[reason])


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(lines, st.sampled_from(LAYOUTS), st.booleans())
def test_fuzz_skip_counts_every_line(ls, layout, crlf):
    text = (b"\r\n" if crlf else b"\n").join(ls)
    d = read_log_text(text, ReadSettings(layout=layout, policy="skip", options=OPTS))
    _account(d)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(lines, st.sampled_from(LAYOUTS))
def test_fuzz_raise_only_log_error(ls, layout):
    try:
        d = read_log_text(b"\n".join(ls), ReadSettings(layout=layout, policy="raise", options=OPTS))
    except LogError as exc:
        assert exc.reason is not None and exc.lineno is not None and exc.lineno >= 1
    else:
        assert d.summary.n_bad == 0


def test_telegram_codes_lookup_and_expression_agree():
    import numpy as np
    import polars as pl

    from usblcal.read.telegrams.engine_numpy import _name_expr, _telegram_codes
    rng = np.random.default_rng(3)
    known = ["$GPGGA", "$INHDT", "$PSIMSSB", "USBLLONG", ":00A0F0 -0012F", "$PASHR", "$GPPSIMSSB", "$PTSAX"]
    junk = [f"$X{v}" for v in rng.integers(0, 10**9, 5000)]
    addr = pl.Series("a", list(rng.choice(known + junk[:10], 300)) + junk + [None, ""])
    expr = addr.to_frame().select(_name_expr(pl.col("a"))).to_series().fill_null(-1).to_numpy()
    assert np.array_equal(_telegram_codes(addr), expr)               # > 4096 distinct: expression path
    small = addr[:300]
    assert np.array_equal(_telegram_codes(small), expr[:300])          # few distinct: one look-up each
    assert (expr[:300] >= 0).sum() > 0 and (expr[300:] == -1).all()
