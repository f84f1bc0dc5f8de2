"""Reports: figures like the paper's and a Markdown page that says what each shows."""
