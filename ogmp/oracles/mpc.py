from ogmp.oracles.base import Oracle


class MPCOracle(Oracle):
    name='mpc'
    def _solve(self, plan): raise NotImplementedError
