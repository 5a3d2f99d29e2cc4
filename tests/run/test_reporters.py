"""`ReporterSet`: every reporter called in order, and what they want of a drive merged."""

from taichi_ads.run.reporters import Generation, Reporter, ReporterSet, Wants


def test_a_reporter_set_calls_each_in_order_and_merges_what_they_want():
    calls = []

    class Quiet(Reporter):
        def on_generation_end(self, gen):
            calls.append(("quiet", gen.index))

    class Short(Reporter):
        def __init__(self, n):
            self.n = n

        def on_generation_start(self, gen):
            calls.append(("short", self.n))
            return Wants(chunk_steps=self.n)

    class Records(Reporter):
        def on_generation_start(self, gen):
            return Wants(record=gen.index % 2 == 0)

    gen = Generation(index=2, cfg=None, out_dir=None, sim=None)
    both = ReporterSet([Quiet(), Short(50), Records(), Short(20)])
    assert both.generation_start(gen) == Wants(record=True, chunk_steps=20)
    assert calls == [("short", 50), ("short", 20)]
    both.generation_end(gen)
    assert calls[-1] == ("quiet", 2)
    assert ReporterSet([Quiet()]).generation_start(gen) == Wants()  # nobody asks: the config's launches
    assert ReporterSet([Records()]).generation_start(Generation(3, None, None, None)) == Wants(record=False)
