"""The Conditional Embedding (CE) model of paper Sec. III-A (torch)."""
