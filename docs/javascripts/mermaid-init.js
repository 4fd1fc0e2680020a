// The bundled mermaid (mermaid.tiny.js, @mermaid-js/tiny 11.17.2, MIT) must not render the page
// on its own at load: Material for MkDocs initialises it and draws each diagram itself.
mermaid.initialize({ startOnLoad: false });
