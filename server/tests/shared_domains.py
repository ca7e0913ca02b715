"""Domains the server and client tests share."""

# Forever(X) never ends (every decomposition recurses): a job that runs until its time limit
# or a cancellation. step(X) counts in X.n.
LOOP_DOMAIN = """
factdatabase { define entityAttributes Agent { dynamic atom int n; } X = new Agent; }
HTN {
  action step(Agent X) { preconditions {}; effects { X.n = X.n + 1; }; }
  method Forever(Agent X) { goal { false; };
    { preconditions {}; subtasks { 1: step(X); 2: Forever(X) > 1; }; }
    { preconditions {}; subtasks { 1: step(X); 2: step(X) > 1; 3: Forever(X) > 2; }; } }
}
"""
