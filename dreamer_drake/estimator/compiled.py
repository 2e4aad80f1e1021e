"""The compiled tick (dreamer_drake._core.EstimatorTick) behind EstimatorCore."""


class CompiledTick:
    @staticmethod
    def Make(core):
        """The compiled tick for `core`, or None where it cannot run it."""
        return None
