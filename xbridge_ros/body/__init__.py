"""The muscle in a body: a MuJoCo vertical hopper in closed loop with the muscle (ROS-free).

Modules: :mod:`.hopper` (the MuJoCo body), :mod:`.muscles` (the cross-bridge MTU and the
Hill-type MTU, one interface), :mod:`.reflex` (feed-forward bursts + delayed Ia feedback),
:mod:`.loop` (the coupling rule and the offline loop), :mod:`.hopping_experiment`
(``xbridge experiment hopping``). See docs/hopping.md.
"""
