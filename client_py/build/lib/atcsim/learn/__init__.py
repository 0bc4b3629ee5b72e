"""The paper's learner: multi-agent SAC (one policy shared by all aircraft) over the client API."""
