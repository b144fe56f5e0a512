"""Tables, figures and the Markdown/HTML report of a study (matplotlib, no pyplot state)."""
