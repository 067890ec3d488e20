"""The paper study, its diagnosis, the robustness table and parameter sweeps (plain Python)."""
