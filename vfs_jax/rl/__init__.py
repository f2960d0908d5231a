"""Learning algorithms, each a PureJaxRL-style pure `init` / `chunk` pair over pytrees: the Double DQN
high level (`ddqn`), its replay ring (`replay`) and evaluation (`evaluate`)."""
